"""Launch the ftop estimator_node (and optionally synthetic_field) with config/estimator.yaml.

    ros2 launch ftop_ros estimator.launch.py problem_file:=/path/problem.yaml
    ros2 launch ftop_ros estimator.launch.py namespace:=uav1 synthetic_field:=true \
        problem_file:=$(ros2 pkg prefix ftop_ros)/share/ftop_ros/config/scenarios/paper_80.yaml

Topics are relative, so ``namespace`` gives one estimator per vehicle (diagnostics go to the
absolute /diagnostics, named after the node).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    """estimator_node with the shipped parameters; the field node when asked."""
    share = get_package_share_directory("ftop_ros")
    parameters = [
        LaunchConfiguration("params_file"),
        {"problem_file": LaunchConfiguration("problem_file")},
    ]
    return LaunchDescription(
        [
            DeclareLaunchArgument("namespace", default_value="", description="Node namespace."),
            DeclareLaunchArgument(
                "params_file",
                default_value=os.path.join(share, "config", "estimator.yaml"),
                description="Parameter file of estimator_node and synthetic_field.",
            ),
            DeclareLaunchArgument(
                "problem_file", default_value="",
                description="Problem YAML with the POIs (empty: wait for `pois`).",
            ),
            DeclareLaunchArgument(
                "synthetic_field", default_value="false",
                description="Also run synthetic_field (simulated measurements).",
            ),
            Node(
                package="ftop_ros", executable="estimator_node", name="estimator_node",
                namespace=LaunchConfiguration("namespace"), parameters=parameters,
                output="screen", emulate_tty=True,
            ),
            Node(
                package="ftop_ros", executable="synthetic_field", name="synthetic_field",
                namespace=LaunchConfiguration("namespace"), parameters=parameters,
                output="screen", emulate_tty=True,
                condition=IfCondition(LaunchConfiguration("synthetic_field")),
            ),
        ]
    )
