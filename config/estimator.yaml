# Parameters of ftop_ros estimator_node and synthetic_field (ros2 run ftop_ros estimator_node
# --ros-args --params-file config/estimator.yaml, or launch/estimator.launch.py). Times are seconds
# of the node clock (use_sim_time works).
#
# Precedence of sampling_rate_hz, as in planner_node (config/planner.yaml): the rate comes from
# the `sampling` section of problem_file (also for POIs from `pois` while problem_file is set)
# unless the parameter is set (here, with -p, or at run time); without a problem file, from the
# default shown. Setting it here makes it win over every problem file (and can differ from the
# rate the planner planned for), so it is left commented out: uncomment to override. The rate
# and its source are logged and shown in the `<node>: inputs` status on /diagnostics.
/**/estimator_node:
  ros__parameters:
    # Frame of POIs and poses (ENU). Read-only.
    frame_id: map
    # The planner's problem YAML with the POIs; empty: wait for a PoiArray on `pois`.
    problem_file: ""
    # POI sampling rate f_s, Hz (see the precedence above).
    # sampling_rate_hz: 1.0
    # Initial variance = factor * w per POI; initial mean.
    initial_variance_factor: 100.0
    initial_mean: 0.0
    # Read positions from `odom` (nav_msgs/Odometry) instead of `pose`. Read-only.
    use_odom: false
    # Instants wait this long for their measurements (0 without a measurement source).
    measurement_wait_s: 0.1
    # A measurement belongs to the instant within this of its stamp (< half a sample period).
    measurement_tolerance_s: 0.01
    # An instant with no pose after it is processed without a position after this long.
    pose_timeout_s: 0.5
    # Largest time between the two poses an instant's position is interpolated from.
    max_pose_gap_s: 1.0
    # Poses and measurements stamped more than this ahead of the clock are rejected.
    future_tolerance_s: 0.2
    # A forward clock step larger than this is reported as a jump.
    clock_jump_threshold_s: 10.0
    # Reported on /diagnostics: prior variance > bound * (1 + variance_margin), checked from
    # bound_grace_loops loops after the trajectory's loop start; no observation for longer than
    # the planned revisit time + revisit_margin_s.
    variance_margin: 0.05
    revisit_margin_s: 2.0
    bound_grace_loops: 1.0
    # Timer periods: the late-pose check and /diagnostics.
    check_period_s: 0.1
    diagnostics_period_s: 1.0

/**/synthetic_field:
  ros__parameters:
    frame_id: map
    problem_file: ""
    # POI sampling rate f_s, Hz: as estimator_node's (see the precedence above).
    # sampling_rate_hz: 1.0
    seed: 0
    initial_mean: 0.0
    initial_variance_factor: 100.0
    use_odom: false
    pose_timeout_s: 0.5
    max_pose_gap_s: 1.0
    future_tolerance_s: 0.2
    clock_jump_threshold_s: 10.0
    check_period_s: 0.1
