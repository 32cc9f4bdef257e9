# Values of several POIs at one instant (the synthetic field publishes its ground truth as this
# on `field_truth`, once per sample instant).

# stamp: the sample instant; frame_id: unused.
std_msgs/Header header

# POI ids and their values (same length, same order).
string[] poi_ids
float64[] values
