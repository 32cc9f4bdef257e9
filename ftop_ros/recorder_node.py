"""recorder_node: a mission's flight record, rosbag2 with MCAP storage.

Subscribes to every mission topic of :data:`ftop_core.records.topics.MISSION_TOPICS` (names
relative, so in a vehicle's namespace it records that vehicle's mission; ``/diagnostics``
absolute) and writes each message as it arrives, still serialised (a raw subscription: the
CDR bytes the publisher sent), with the node clock's receive time as its log time, into a
rosbag2 directory with MCAP storage (:class:`ftop_core.records.writer.RecordWriter`): what
``ros2 bag record -s mcap`` writes, message definitions embedded, so ``ros2 bag info`` /
``ros2 bag play``, Foxglove and ``ftop report`` open it without the ftop_msgs package.

A node rather than a part of the launcher: it is one more process of the mission, so ``ros2
launch`` files start it like any node (``record:=true``), it records the topics of its own
namespace, and it lives on its own: a crash of the demo's process or of another node does not
cut the record short; it closes the record (index, summary, metadata.yaml) on SIGINT/SIGTERM.
And unlike ``ros2 bag record`` it needs no ROS install (pip route) and knows each topic's QoS.

QoS (per :mod:`ftop_core.records.topics`): latched topics RELIABLE, TRANSIENT_LOCAL, depth 10
(so it gets the current trajectory, state, ... when it starts late); streams RELIABLE,
VOLATILE, depth 200.

Parameters (read-only): ``output`` (the record's directory; it must not exist; empty:
``ftop_record_YYYYmmdd-HHMMSS`` in the working directory) and ``topics`` (comma-separated
names from the list; empty: all of them). Invalid parameters: one line on stderr, exit 2.
"""

from __future__ import annotations

import importlib
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from ftop_core.records.bag import RecordError
from ftop_core.records.topics import LATCHED, MISSION_TOPICS, RecordedTopic
from ftop_core.records.writer import RecordWriter, mission_typestore
from ftop_core.stop_signals import stop_on_signals
from ftop_ros.node_parameters import parameter_descriptor

__all__ = ["PARAMETERS", "RecorderNode", "RecorderSettings", "main", "settings_from_parameters"]

NODE_NAME = "recorder_node"

LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)

# name -> (default, description, range or None, read_only)
PARAMETERS: dict[str, tuple[Any, str, Any, bool]] = {
    "output": ("", "Directory of the record (rosbag2, MCAP storage); must not exist. Empty: "
               "ftop_record_YYYYmmdd-HHMMSS in the working directory.", None, True),
    "topics": ("", "Comma-separated mission topics to record (names as in "
               "ftop_core.records.topics); empty: all of them.", None, True),
}


@dataclass(frozen=True)
class RecorderSettings:
    """Validated parameters: the record's directory and the topics to record."""

    output: Path
    topics: tuple[RecordedTopic, ...]


def settings_from_parameters(values: Mapping[str, Any], now: float | None = None
                             ) -> RecorderSettings:
    """Validate parameter values; ValueError says which one and why."""
    output = str(values["output"]).strip()
    if not output:
        stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(now))
        output = f"ftop_record_{stamp}"
    path = Path(output)
    if path.exists():
        raise ValueError(f"output: {path} exists already (a record is never overwritten)")
    names = [n.strip() for n in str(values["topics"]).split(",") if n.strip()]
    known = {t.name: t for t in MISSION_TOPICS}
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(f"topics: {', '.join(unknown)} not a mission topic; known: "
                         + ", ".join(known))
    topics = tuple(known[n] for n in names) if names else MISSION_TOPICS
    return RecorderSettings(path, topics)


def _share_dir(package: str) -> Path | None:
    """A package's installed share directory, or None.

    The ament index (AMENT_PREFIX_PATH), else this interpreter's prefix (the pip route: the
    venv is the prefix, nothing sourced).
    """
    try:
        from ament_index_python.packages import (
            PackageNotFoundError,
            get_package_share_directory,
        )

        return Path(get_package_share_directory(package))
    except (ImportError, PackageNotFoundError, ValueError, KeyError, OSError):
        candidate = Path(sys.prefix) / "share" / package
        return candidate if candidate.is_dir() else None


def _message_class(type_name: str) -> Any:
    package, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


class RecorderNode(Node):
    """Raw subscriptions to the mission topics, written to a record (see the module)."""

    def __init__(self, settings: RecorderSettings | None = None, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        if settings is None:
            for name, (default, description, value_range, read_only) in PARAMETERS.items():
                self.declare_parameter(name, default, parameter_descriptor(
                    name, default, description, value_range, read_only))
            settings = settings_from_parameters(
                {name: self.get_parameter(name).value for name in PARAMETERS})
        self.settings = settings
        typestore = mission_typestore([t.type for t in settings.topics], _share_dir)
        self.writer = RecordWriter(settings.output, typestore)
        self.write_errors = 0
        self._closed = False
        for topic in settings.topics:
            qos = LATCHED_QOS if topic.durability == LATCHED else STREAM_QOS
            full_name = self.resolve_topic_name(topic.name)
            self.create_subscription(
                _message_class(topic.type), topic.name,
                lambda raw, t=topic, n=full_name: self._on_message(n, t, raw), qos, raw=True)
        self.get_logger().info(
            f"recording {len(settings.topics)} topics into {settings.output} (rosbag2, mcap): "
            + ", ".join(t.name for t in settings.topics))

    def _on_message(self, name: str, topic: RecordedTopic, raw: bytes) -> None:
        if self._closed:
            return
        try:
            self.writer.write(name, topic.type, topic.durability,
                              self.get_clock().now().nanoseconds, raw)
        except Exception as error:  # noqa: BLE001 - one bad write must not end the record
            self.write_errors += 1
            if self.write_errors == 1:
                self.get_logger().error(f"{name}: message not written: {error}")

    def close(self) -> None:
        """Close the record (index, summary, metadata.yaml); logs what it holds."""
        if self._closed:
            return
        self._closed = True
        self.writer.close()
        counts = self.writer.counts
        self.get_logger().info(
            f"wrote {self.settings.output}: {sum(counts.values())} messages on {len(counts)} "
            "topics" + (f" ({self.write_errors} not written)" if self.write_errors else ""))


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run ftop_ros recorder_node``: record until SIGINT/SIGTERM."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = stop_on_signals()
    node = None
    executor = SingleThreadedExecutor()
    status = 0
    try:
        try:
            node = RecorderNode()
        except (ValueError, RecordError) as error:
            print(f"{NODE_NAME}: invalid parameter {error}", file=sys.stderr, flush=True)
            status = 2
            return
        executor.add_node(node)
        while rclpy.ok() and not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.close()
        executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        if status:
            sys.exit(status)


if __name__ == "__main__":
    main()
