# One point of interest (POI) to monitor persistently.
#
# The POI carries a scalar state observed by a Kalman filter: between samples its variance grows
# by process_noise per second; each observation (made while the vehicle is within radius of
# position, measured in the x-y plane) has variance measurement_noise.

# Unique identifier of the POI (non-empty; unique within one PoiArray).
string id

# Position of the POI, metres, ENU, in the frame of the enclosing message's header
# (PoiArray.header.frame_id).
geometry_msgs/Point position

# Observation radius, metres: the POI is observed while the horizontal (x-y) distance between
# the vehicle and position is at most this value. Must be > 0.
float64 radius

# Process noise w: growth rate of the POI's variance, (unit of the state)^2 per second. Must be > 0.
float64 process_noise

# Measurement noise v: variance of one observation, (unit of the state)^2. Must be > 0.
float64 measurement_noise
