"""The demo mission's nodes under a full ROS 2 install (``make demo`` starts the same ones).

    ros2 launch ftop_ros demo.launch.py                       # sitl_vehicle + every node + RViz
    ros2 launch ftop_ros demo.launch.py rviz:=false \
        problem_file:=$(ros2 pkg prefix ftop_ros)/share/ftop_ros/config/scenarios/demo_small.yaml

Every node gets ``config/demo.yaml`` (the file ``ftop_demo`` uses) and the scenario as its
``problem_file``. With ``vehicle:=false`` no sitl_vehicle is started: run a real ArduCopter
SITL sending to udp 127.0.0.1:14550 instead (``--serial0 udpclient:127.0.0.1:14550``). The
mid-flight replan of ``make demo`` is a PoiArray on ``pois``: publish
``config/scenarios/demo_replan.yaml``'s POIs (e.g. with ``ros2 topic pub``) to see it here.
With ``record:=true`` (the default) recorder_node writes the flight record of every mission topic
(rosbag2, MCAP storage) into ``record_output`` (default: ``ftop_record_<date>-<time>`` in the
working directory); ``ftop report <record>`` then prints the report and draws the picture that
``make demo`` shows.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    """The vehicle stand-in, tracker, planner, estimator, synthetic field and RViz."""
    share = get_package_share_directory("ftop_ros")
    params_file = os.path.join(share, "config", "demo.yaml")
    problem = {"problem_file": LaunchConfiguration("problem_file")}

    def node(executable: str, extra: list | None = None, **kwargs) -> Node:
        return Node(package="ftop_ros", executable=executable, name=executable,
                    namespace=LaunchConfiguration("namespace"),
                    parameters=[params_file, *(extra or [])], output="screen",
                    emulate_tty=True, **kwargs)

    return LaunchDescription(
        [
            DeclareLaunchArgument("namespace", default_value="", description="Node namespace."),
            DeclareLaunchArgument(
                "problem_file",
                default_value=os.path.join(share, "config", "scenarios", "demo.yaml"),
                description="Problem YAML of the mission.",
            ),
            DeclareLaunchArgument("vehicle", default_value="true",
                                  description="Start sitl_vehicle (false: bring your own)."),
            DeclareLaunchArgument("rviz", default_value="true", description="Start RViz."),
            DeclareLaunchArgument("record", default_value="true",
                                  description="Start recorder_node (the flight record)."),
            DeclareLaunchArgument("record_output", default_value="",
                                  description="Directory of the record (empty: "
                                              "ftop_record_<date>-<time>)."),
            node("recorder_node", [{"output": LaunchConfiguration("record_output")}],
                 condition=IfCondition(LaunchConfiguration("record"))),
            node("sitl_vehicle", condition=IfCondition(LaunchConfiguration("vehicle"))),
            node("tracker_node"),
            node("planner_node", [problem]),
            node("estimator_node", [problem]),
            node("synthetic_field", [problem]),
            Node(
                package="rviz2", executable="rviz2", name="rviz2",
                arguments=["-d", os.path.join(share, "config", "ftop.rviz")],
                condition=IfCondition(LaunchConfiguration("rviz")),
            ),
        ]
    )
