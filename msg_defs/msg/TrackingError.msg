# Tracking error of the ftop tracker: the vehicle's measured position minus the reference (the
# trajectory, approach or hold point) at the time of the measurement, metres, ENU.

# stamp: time of the measurement (node clock); frame_id: the tracker's frame_id.
std_msgs/Header header

# Horizontal distance, m (>= 0).
float64 horizontal

# Vertical error, m (positive: the vehicle is above the reference).
float64 vertical

# The full error vector, m, ENU.
geometry_msgs/Vector3 error
