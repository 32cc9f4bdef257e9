# One measurement of a POI's scalar state, as a sensor driver (or the synthetic field)
# publishes it on `measurements`.
#
# The estimator uses it at the sample instant nearest to header.stamp (within its
# measurement_tolerance_s parameter), when the vehicle is inside the POI's region at that
# instant; its noise variance is the POI's measurement_noise.

# stamp: the sample instant the measurement was taken at (the publisher's ROS clock, the same
# clock as the estimator's); frame_id: unused.
std_msgs/Header header

# Id of the measured POI (as in ftop_msgs/PointOfInterest.id).
string poi_id

# Measured value, in the unit of the POI's state.
float64 value
