# Parameters of the demo mission: `make demo` (ftop_demo starts each node with this file) and
# launch/demo.launch.py under a full ROS install use the same file. The problem_file of
# planner_node, estimator_node and synthetic_field is given on the command line (it is a path:
# config/scenarios/demo.yaml by default). Keys are the nodes' names.
sitl_vehicle:
  ros__parameters:
    # ArduCopter-like stand-in, sending to the tracker as the real SITL's --serial0 would.
    flavour: ardupilot
    mavlink_urls: ["udpout:127.0.0.1:14550"]
tracker_node:
  ros__parameters:
    mavlink_url: udpin:127.0.0.1:14550
    autopilot: auto
    auto_start: true
    takeoff_altitude: 10.0
    setpoint_rate_hz: 20.0
    on_exit: hold
    limits_check: refuse
planner_node:
  ros__parameters:
    planning_budget_s: 2.0
    use_vehicle_limits: true
estimator_node:
  ros__parameters:
    variance_margin: 0.05
synthetic_field:
  ros__parameters:
    seed: 1
recorder_node:
  ros__parameters:
    # every mission topic (ftop_core/records/topics.py); the record's directory is given on
    # the command line (ftop_demo: <output>/bag; the launch file: record_output)
    topics: ""
