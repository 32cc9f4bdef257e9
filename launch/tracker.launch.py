"""Launch the ftop tracker_node (needs a full ROS 2 install).

    ros2 launch ftop_ros tracker.launch.py mavlink_url:=udpin:127.0.0.1:14550
    ros2 launch ftop_ros tracker.launch.py namespace:=uav1 mavlink_url:=tcp:127.0.0.1:5760 \
        auto_start:=true

Topics are relative, so ``namespace`` gives one tracker per vehicle (with the planner and the
estimator of that vehicle in the same namespace). ``auto_start`` is false by default: the node
then waits until someone else put the vehicle in GUIDED / OFFBOARD and airborne.
``record:=true`` also starts recorder_node in the same namespace: the flight record of the
vehicle's mission topics (rosbag2, MCAP) in ``record_output`` (default
``ftop_record_<date>-<time>`` in the working directory), for ``ftop report``.
``signing_key_file:=PATH`` signs the MAVLink link (docs/flying.md, "A signed link").
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description() -> LaunchDescription:
    """tracker_node with the link, autopilot and start-up chosen on the command line."""
    return LaunchDescription(
        [
            DeclareLaunchArgument("namespace", default_value="", description="Node namespace."),
            DeclareLaunchArgument("mavlink_url", default_value="udpin:127.0.0.1:14550",
                                  description="pymavlink connection string of the vehicle."),
            DeclareLaunchArgument("autopilot", default_value="auto",
                                  description="auto, ardupilot or px4."),
            DeclareLaunchArgument("auto_start", default_value="false",
                                  description="Set the mode, arm and take off by ourselves."),
            DeclareLaunchArgument("on_exit", default_value="hold",
                                  description="hold or land on shutdown."),
            DeclareLaunchArgument("signing_key_file", default_value="",
                                  description="MAVLink 2 signing key file (empty: unsigned; "
                                              "docs/flying.md)."),
            DeclareLaunchArgument("record", default_value="false",
                                  description="Also start recorder_node (the flight record)."),
            DeclareLaunchArgument("record_output", default_value="",
                                  description="Directory of the record (empty: "
                                              "ftop_record_<date>-<time>)."),
            Node(
                package="ftop_ros",
                executable="recorder_node",
                name="recorder_node",
                namespace=LaunchConfiguration("namespace"),
                parameters=[{"output": LaunchConfiguration("record_output")}],
                condition=IfCondition(LaunchConfiguration("record")),
                output="screen",
                emulate_tty=True,
            ),
            Node(
                package="ftop_ros",
                executable="tracker_node",
                name="tracker_node",
                namespace=LaunchConfiguration("namespace"),
                parameters=[{
                    "mavlink_url": LaunchConfiguration("mavlink_url"),
                    "autopilot": LaunchConfiguration("autopilot"),
                    "auto_start": ParameterValue(LaunchConfiguration("auto_start"),
                                                 value_type=bool),
                    "on_exit": LaunchConfiguration("on_exit"),
                    "signing_key_file": LaunchConfiguration("signing_key_file"),
                }],
                output="screen",
                emulate_tty=True,
            ),
        ]
    )
