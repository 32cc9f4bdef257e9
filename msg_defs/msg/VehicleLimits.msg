# Limits of the autopilot that flies the setpoints, as read from its parameters (published by
# tracker_node, latched). The autopilot reshapes setpoints beyond these, so a trajectory planned
# with larger limits is not flown as planned. A value of 0 means "not known" (parameter absent
# or not read yet).

# stamp: when the parameters were read; frame_id: unused.
std_msgs/Header header

# "ardupilot" or "px4".
string autopilot

# Horizontal speed limit, m/s (ArduCopter WP_SPD, or WPNAV_SPEED / 100; PX4 MPC_XY_VEL_MAX).
float64 v_max

# Horizontal acceleration limit, m/s^2 (ArduCopter WP_ACC, or WPNAV_ACCEL / 100; PX4
# MPC_ACC_HOR_MAX).
float64 a_max

# Lean (tilt) angle limit, rad (ArduCopter ATC_ANGLE_MAX in deg, or ANGLE_MAX in cdeg; PX4
# MPC_TILTMAX_AIR in deg). At constant altitude it bounds the horizontal acceleration by
# g tan(lean_angle_max).
float64 lean_angle_max

# Horizontal jerk limit of the autopilot's input shaping, m/s^3 (ArduCopter PSC_JERK_NE or
# PSC_JERK_XY; PX4 MPC_JERK_MAX).
float64 j_max

# The parameters read, by the autopilot's names, and their raw values in its own units.
string[] parameter_names
float64[] parameter_values
