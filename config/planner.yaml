# Parameters of ftop_ros planner_node (ros2 run ftop_ros planner_node --ros-args --params-file
# config/planner.yaml, or launch/planner.launch.py; `planner_node --help` lists every parameter
# with its range). The `/**` key applies to the node under any name and namespace.
#
# Precedence of the limits (v_max, a_max, j_max, altitude, sampling_rate_hz): a limit comes from
# the `vehicle` / `sampling` sections of problem_file unless its parameter is set (here, with -p,
# or at run time); without a problem file, from the default shown. Setting one here makes it win
# over every problem file, so they are left commented out: uncomment to override. With
# use_vehicle_limits, the autopilot's smaller limits (topic `vehicle_limits`) win over both.
# `status` says where each limit came from.
/**:
  ros__parameters:
    # Vehicle limits (paper Sec. 6.1): speed m/s, acceleration m/s^2, jerk m/s^3 (0 = none).
    # v_max: 16.0
    # a_max: 17.3
    # j_max: 0.0
    # Flight altitude, m (z in frame_id), and the POI sampling rate f_s, Hz.
    # altitude: 20.0
    # sampling_rate_hz: 1.0
    # Plan within the limits the tracker reads from the autopilot (the smaller of both).
    use_vehicle_limits: true
    # Frame of the POIs and of everything published (ENU). Read-only.
    frame_id: map
    # Problem YAML planned at start-up; empty: wait for a PoiArray on `pois`.
    problem_file: ""
    # Longest time loading problem_file may take, s; PoiArrays/files with more POIs are refused.
    problem_file_timeout_s: 30.0
    max_pois: 5000
    # A replanned trajectory switches at least this long after it is published, s.
    planning_budget_s: 2.0
    # POIs with |x| or |y| beyond this many metres are rejected.
    area_half_size_m: 10000.0
    # Pose spacing of the published nav_msgs/Path, s.
    path_spacing_s: 0.5
    # Optimiser: "exact" observations (or "gka"), tour heuristic seed, region knot spacing (s).
    observations_method: exact
    tour_seed: 0
    knot_spacing_s: 0.1
