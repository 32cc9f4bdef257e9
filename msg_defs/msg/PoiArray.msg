# A set of points of interest, all expressed in header.frame_id (ENU, e.g. "map").

# Stamp (time the set was issued) and frame of every POI position.
std_msgs/Header header

# The points of interest (order carries no meaning; ids are unique).
PointOfInterest[] pois
