"""Shared pytest set-up. ROS part: every test run gets its own ROS domain on loopback."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from hypothesis import Phase, settings
from ros_helpers import ensure_ament_prefix_path, isolate_ros_environment, rclpy_context

# benchmarks/mutation.py (--hypothesis-profile=mutation): the same examples for every mutant,
# and a failing example is not shrunk (a killed mutant needs no minimal example, and shrinking
# takes most of the time of a kill).
settings.register_profile("mutation", derandomize=True, database=None, deadline=None,
                          phases=(Phase.explicit, Phase.reuse, Phase.generate))

# Lanes of tests/run_lanes.sh (make test runs them concurrently): the real-autopilot flights,
# the other tests that run nodes or MAVLink peers in real time, and (unmarked) pure computation.
SITL_MODULES = frozenset({"test_signing_sitl", "test_system_sitl", "test_tracker_sitl"})
ROS_MODULES = frozenset({
    "test_autopilot_clock", "test_demo", "test_estimator_node", "test_interfaces_doc",
    "test_launcher", "test_mavlink_battery",
    "test_mavlink_connection", "test_mavlink_endpoints", "test_mavlink_flight",
    "test_mavlink_link_guard", "test_planner_follows_tracker", "test_planner_node",
    "test_planner_node_fuzz", "test_planner_zones", "test_ros_domains", "test_ros_messages",
    "test_sitl_differential", "test_sitl_vehicle", "test_sitl_vehicle_commands",
    "test_sitl_vehicle_px4", "test_sorties_flight", "test_tracker_node",
})


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        module = item.path.stem
        if module in SITL_MODULES:
            item.add_marker(pytest.mark.sitl)
        if module in SITL_MODULES or module in ROS_MODULES:
            item.add_marker(pytest.mark.ros)


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "sitl: flies a real autopilot SITL (lane sitl)")
    config.addinivalue_line("markers", "ros: runs nodes or MAVLink peers in real time")
    # Before any rclpy.init in this process: the caller's ROS_DOMAIN_ID, or a free one claimed
    # for this run (unique on this machine, <= 232 for Fast DDS); discovery on loopback.
    # Child processes inherit both settings through os.environ.
    try:
        isolate_ros_environment()
    except (ValueError, RuntimeError) as error:
        raise pytest.UsageError(str(error)) from error
    ensure_ament_prefix_path()


@pytest.fixture
def ros_context() -> Iterator[Any]:
    """An initialised rclpy Context of its own, shut down after the test.

    Pass it on as `context=` to rclpy.create_node / executors. rclpy is imported here, so that
    collecting tests that need no ROS does not load it.
    """
    yield from rclpy_context()
