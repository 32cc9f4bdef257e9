"""The topics of a monitoring mission that a flight record holds: the one list of them.

Every topic an ftop node publishes (and the inputs that others publish to it: ``pois``,
``measurements``), with its message type and how it is published: ``latched`` (RELIABLE,
TRANSIENT_LOCAL, the last message kept for late joiners: trajectory, status, state, ...) or
``stream`` (RELIABLE, VOLATILE). The recorder (:mod:`ftop_ros.recorder_node`) subscribes to
these, the report (:mod:`ftop_core.records.mission`) reads them back by the same names; a new
topic of a node (e.g. a battery state) is one more row here. Names are relative (a vehicle's
namespace prefixes them) except ``/diagnostics``, absolute by ROS convention.

Plain data, no ROS import (ftop_core never imports rclpy or ROS messages).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["LATCHED", "MISSION_TOPICS", "STREAM", "RecordedTopic", "topic_by_name"]

LATCHED = "latched"
STREAM = "stream"


@dataclass(frozen=True)
class RecordedTopic:
    """One topic of a mission record.

    Attributes:
        name: topic name, relative (``pose``) or absolute (``/diagnostics``).
        type: ROS 2 type name, ``package/msg/Name``.
        durability: :data:`LATCHED` or :data:`STREAM` (see the module docstring).
        publisher: the node that publishes it in an ftop mission (or "a sensor", "the user").
    """

    name: str
    type: str
    durability: str
    publisher: str


MISSION_TOPICS: tuple[RecordedTopic, ...] = (
    RecordedTopic("pois", "ftop_msgs/msg/PoiArray", STREAM, "the user (POI updates)"),
    RecordedTopic("trajectory", "ftop_msgs/msg/Trajectory", LATCHED, "planner_node"),
    RecordedTopic("status", "ftop_msgs/msg/PlannerStatus", LATCHED, "planner_node"),
    RecordedTopic("path", "nav_msgs/msg/Path", LATCHED, "planner_node"),
    RecordedTopic("markers", "visualization_msgs/msg/MarkerArray", LATCHED, "planner_node"),
    RecordedTopic("pose", "geometry_msgs/msg/PoseStamped", STREAM, "tracker_node"),
    RecordedTopic("odom", "nav_msgs/msg/Odometry", STREAM, "tracker_node"),
    RecordedTopic("setpoint", "geometry_msgs/msg/PoseStamped", STREAM, "tracker_node"),
    RecordedTopic("tracking_error", "ftop_msgs/msg/TrackingError", STREAM, "tracker_node"),
    RecordedTopic("state", "ftop_msgs/msg/TrackerState", LATCHED, "tracker_node"),
    RecordedTopic("vehicle_limits", "ftop_msgs/msg/VehicleLimits", LATCHED, "tracker_node"),
    RecordedTopic("estimates", "ftop_msgs/msg/PoiEstimateArray", STREAM, "estimator_node"),
    RecordedTopic("max_variance", "std_msgs/msg/Float64", STREAM, "estimator_node"),
    RecordedTopic("measurements", "ftop_msgs/msg/PoiMeasurement", STREAM,
                  "a sensor, or synthetic_field"),
    RecordedTopic("field_truth", "ftop_msgs/msg/PoiValues", STREAM, "synthetic_field"),
    RecordedTopic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", STREAM,
                  "estimator_node, synthetic_field"),
    RecordedTopic("true_pose", "geometry_msgs/msg/PoseStamped", STREAM, "sitl_vehicle"),
)


def topic_by_name(name: str) -> RecordedTopic:
    """The row of ``name`` (as written in :data:`MISSION_TOPICS`); KeyError if none."""
    for topic in MISSION_TOPICS:
        if topic.name == name:
            return topic
    raise KeyError(f"{name!r} is not a mission topic; known: "
                   + ", ".join(t.name for t in MISSION_TOPICS))
