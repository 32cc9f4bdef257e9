"""Launch the ftop planner_node with config/planner.yaml (needs a full ROS 2 install).

    ros2 launch ftop_ros planner.launch.py
    ros2 launch ftop_ros planner.launch.py namespace:=uav1 \
        problem_file:=$(ros2 pkg prefix ftop_ros)/share/ftop_ros/config/scenarios/paper_80.yaml

Topics and the service are relative, so ``namespace`` gives one planner per vehicle.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    """planner_node with the shipped parameters; problem_file and namespace as arguments."""
    share = get_package_share_directory("ftop_ros")
    return LaunchDescription(
        [
            DeclareLaunchArgument("namespace", default_value="", description="Node namespace."),
            DeclareLaunchArgument(
                "params_file",
                default_value=os.path.join(share, "config", "planner.yaml"),
                description="Parameter file of planner_node.",
            ),
            DeclareLaunchArgument(
                "problem_file",
                default_value="",
                description="Problem YAML planned at start-up (empty: wait for `pois`).",
            ),
            Node(
                package="ftop_ros",
                executable="planner_node",
                name="planner_node",
                namespace=LaunchConfiguration("namespace"),
                parameters=[
                    LaunchConfiguration("params_file"),
                    {"problem_file": LaunchConfiguration("problem_file")},
                ],
                output="screen",
                emulate_tty=True,
            ),
        ]
    )
