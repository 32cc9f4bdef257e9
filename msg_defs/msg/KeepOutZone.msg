# A place the vehicle must never cross (planner_node keeps clearance_m off it).
#
# Either a polygon (x-y vertices, metres, ENU, in the frame of the enclosing Zones message's
# header; z is ignored; a simple polygon of 3 to 200 vertices) or, with an empty polygon, a
# circle of centre (x, y) and radius.

# Unique identifier of the zone (non-empty; unique within one Zones message).
string id

# Vertices of the polygon, in order (the last is joined to the first). Empty: the circle form.
geometry_msgs/Point[] polygon

# Circle form only: centre (x, y; z ignored), metres, and radius, metres (> 0).
geometry_msgs/Point center
float64 radius
