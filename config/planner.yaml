# Parameters of ftop_ros planner_node (ros2 run ftop_ros planner_node --ros-args --params-file
# config/planner.yaml, or launch/planner.launch.py). Every physical limit of the planner is here.
# These parameters win over the `vehicle` and `sampling` sections of problem_file; the file
# contributes the POIs. The `/**` key applies to the node under any name and namespace.
/**:
  ros__parameters:
    # Vehicle limits (paper Sec. 6.1): speed m/s, acceleration m/s^2, jerk m/s^3 (0 = none).
    v_max: 16.0
    a_max: 17.3
    j_max: 0.0
    # Flight altitude, m (z in frame_id), and the POI sampling rate f_s, Hz.
    altitude: 20.0
    sampling_rate_hz: 1.0
    # Frame of the POIs and of everything published (ENU). Read-only.
    frame_id: map
    # Problem YAML planned at start-up; empty: wait for a PoiArray on `pois`.
    problem_file: ""
    # A replanned trajectory switches this long after the optimiser finishes, s.
    planning_budget_s: 2.0
    # POIs with |x| or |y| beyond this many metres are rejected.
    area_half_size_m: 10000.0
    # Pose spacing of the published nav_msgs/Path, s.
    path_spacing_s: 0.5
    # Optimiser: "exact" observations (or "gka"), tour heuristic seed, region knot spacing (s).
    observations_method: exact
    tour_seed: 0
    knot_spacing_s: 0.1
