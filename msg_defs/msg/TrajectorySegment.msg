# One piece of an ftop trajectory: a straight line flown at constant velocity, or a uniform
# cubic B-spline. Positions are metres (ENU) in the frame of the enclosing Trajectory's header,
# times are seconds.
#
# Evaluate at a local time u = t - start_time, 0 <= u <= duration:
#   TYPE_LINE:    p(u) = start + velocity * u          (acceleration and jerk are zero)
#   TYPE_BSPLINE: with dt = knot_spacing, c = control_points (M + 3 points, M >= 1 intervals,
#                 duration = M * dt), interval j = min(floor(u / dt), M - 1), s = u / dt - j:
#                 p(u) = [1, s, s^2, s^3] * B * [c_j, c_j+1, c_j+2, c_j+3]^T with
#                 B = 1/6 * [[1, 4, 1, 0], [-3, 0, 3, 0], [3, -6, 3, 0], [-1, 3, -3, 1]];
#                 the k-th time derivative is the k-th derivative in s divided by dt^k.
#                 (the spline of scipy.interpolate.BSpline with knots (i - 3) * dt, i = 0..M+6)

uint8 TYPE_LINE = 0
uint8 TYPE_BSPLINE = 1

# TYPE_LINE or TYPE_BSPLINE.
uint8 type

# Start of the segment, s, on the time axis of the part that holds it (Trajectory.transition:
# seconds from Trajectory.start_stamp; Trajectory.segments: loop time, seconds from the loop
# start). Segments of one part are contiguous: start_time[k + 1] = start_time[k] + duration[k].
float64 start_time

# Length of the segment, s (>= 0).
float64 duration

# TYPE_BSPLINE only: time between consecutive knots, s (> 0); duration = M * knot_spacing.
float64 knot_spacing

# TYPE_BSPLINE only: the M + 3 control points, metres. Empty for TYPE_LINE.
geometry_msgs/Point[] control_points

# TYPE_LINE only: position at start_time, metres.
geometry_msgs/Point start

# TYPE_LINE only: constant velocity, m/s.
geometry_msgs/Vector3 velocity

# Id of the POI whose observation region this segment dwells in; empty if none.
string poi_id
