# Geofence and keep-out zones for planner_node (topic `zones`). A message replaces the zones in
# force (those of problem_file or of an earlier message) and triggers a replan; a message with
# no fence and no keep-out zone removes them. Positions are metres, ENU, in header.frame_id
# (empty: the planner's frame_id).

std_msgs/Header header

# The fence: vertices (x, y; z ignored) of the simple polygon the vehicle stays inside
# (3 to 200 vertices). Empty: no fence.
geometry_msgs/Point[] fence

# Altitude limits of the fence, metres (NaN: none). The planned altitude must lie within them.
float64 altitude_min
float64 altitude_max

# Places never to cross.
KeepOutZone[] keep_out

# Distance kept from every boundary, metres (NaN: the default, 2 m: twice the tracking error
# a flight is accepted with).
float64 clearance_m
