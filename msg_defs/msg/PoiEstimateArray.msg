# The estimator's state of every POI at one sample instant (published on `estimates` once per
# processed instant).
#
# Sample instants are t_k = ceil(k * 1e9 / sampling_rate) ns on the estimator's ROS clock
# (k = sample_index), so use_sim_time works. An instant is processed once the poses on both
# sides of it have arrived (or after the estimator's pose_timeout_s), and never again.

# stamp: the sample instant t_k; frame_id: frame of `position` (ENU, e.g. "map").
std_msgs/Header header

# k, the index of the instant on the grid above.
uint64 sample_index

# f_s, Hz.
float64 sampling_rate

# Number of sample intervals this step covers: 1 normally; more when a stretch of instants that
# no pose could cover (a forward clock jump) was processed as one step.
uint32 samples_covered

# Whether a vehicle position was available at the instant; if not, nothing was observed.
bool position_valid

# The vehicle position at the instant, interpolated between poses (metres, ENU, header.frame_id).
geometry_msgs/Point position

# The trajectory whose bounds and loop windows are in force (0: none).
uint64 trajectory_id

# Start of the current loop window (the trajectory's loop windows, see the README; without a
# trajectory, the first instant the estimator processed).
builtin_interfaces/Time loop_start

# Largest prior_variance over the POIs (also published on `max_variance`).
float64 max_variance

# One element per POI, in the order of the POI set.
PoiEstimate[] estimates
