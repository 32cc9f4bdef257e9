"""Shared pytest set-up. ROS part: every test run gets its own ROS domain on loopback."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from ros_helpers import ensure_ament_prefix_path, isolate_ros_environment


def pytest_configure(config: pytest.Config) -> None:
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
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield context
    finally:
        context.try_shutdown()
