# A planned persistent-monitoring trajectory of the ftop planner: an optional transition
# prefix, then a periodic loop, in exact piecewise form (see TrajectorySegment), so that it can be
# evaluated without ftop_core.
#
# Timing contract (tau = now - start_stamp, on the tracker's ROS clock, so use_sim_time works):
#   tau < 0:                        not active yet; keep flying the previous trajectory.
#   0 <= tau < transition_duration: evaluate the transition segments at tau.
#   tau >= transition_duration:     evaluate the loop segments at the loop time
#                                   (tau - transition_duration) mod period.
# A first trajectory has no transition (transition_duration = 0) and starts when it is
# published (start_stamp = header.stamp): loop time = tau mod period.
# A replanned one starts at start_stamp, the switch time, with
#     start_stamp >= header.stamp + planning_budget_s       (the planner's parameter)
# i.e. at least the budget after the planner published it (on the planner's clock), from the
# state of the previously published trajectory at that instant: position, velocity and
# acceleration are continuous there, and again where the transition joins the loop (at loop
# time 0). A tracker keeps flying the previous trajectory until start_stamp and switches to the
# new one exactly then. Every stamp of the planner (header, start_stamp, status, path poses)
# is on one clock, the node's ROS clock (sim time with use_sim_time).

# stamp: when the planner published this message; frame_id: frame of every position ("map").
std_msgs/Header header

# Identifier, increasing by one with each trajectory one planner_node run publishes (first: 1,
# no gaps); PlannerStatus.trajectory_id names the trajectory a status refers to.
uint64 trajectory_id

# Time origin (tau = 0) of this trajectory, see the timing contract above.
builtin_interfaces/Time start_stamp

# Transition prefix: contiguous segments from tau = 0 to tau = transition_duration (empty if 0).
float64 transition_duration
TrajectorySegment[] transition

# Loop period T, s (a whole number of sampling periods 1 / sampling_rate).
float64 period

# The loop: contiguous segments covering loop time [0, period); it repeats with the period.
TrajectorySegment[] segments

# POI ids in visit order along the loop.
string[] visit_order

# Per POI, in the order of poi_ids: observations per loop (d_i) and the predicted steady-state
# peak variance (the planner's bound). max_variance is the largest of them.
string[] poi_ids
uint32[] observations
float64[] peak_variance
float64 max_variance

# Per POI, in the order of poi_ids: the centre of its observation region (m, ENU, in
# header.frame_id) and its radius (m, x-y distance), as planned: what a flight record's
# coverage is counted against. Empty from a planner that does not fill them.
geometry_msgs/Point[] poi_positions
float64[] poi_radii

# Limits the trajectory was planned with: speed m/s, acceleration m/s^2, jerk m/s^3; 0 = none.
float64 v_max
float64 a_max
float64 j_max

# Sampling rate f_s of the POI observations, Hz.
float64 sampling_rate

# Sorties: persistent monitoring beyond one battery (a problem with an endurance,
# ftop_core/planning/sorties.py). has_mission false: none, and every field below is 0 / empty.
# With has_mission, the periodic part above (period, segments) is one whole mission cycle, and
# the timing contract is unchanged: from the hover point above the base (hover_position, at
# rest) onto the loop, passes of the monitoring loop, back to the hover point, then the
# turnaround: for loop times [turnaround_start, turnaround_start + turnaround_duration)
# (mod period) the segments hold the vehicle at rest at hover_position (a tracker that knows
# nothing of sorties hovers there); a tracker that does descends, lands at base_position,
# disarms, waits for a fresh battery (swap or charge), arms, takes off, climbs back to
# hover_position and flies on at the end of the turnaround. The sensor observes nothing during
# the turnaround. peak_variance and max_variance are then the exact bounds over the whole
# cycle; continuous_max_variance is the loop's bound without sorties.
bool has_mission
geometry_msgs/Point base_position
geometry_msgs/Point hover_position
float64 turnaround_start
float64 turnaround_duration
# Flight time of one sortie (hover point to hover point), s; the battery's usable flight time
# endurance_s * (1 - reserve) is at least this.
float64 sortie_time
float64 endurance_s
float64 reserve
# The monitoring loop inside the cycle: its period, s, and the passes of it per sortie.
float64 loop_period
uint32 loop_passes
float64 continuous_max_variance
