"""ftop_msgs over real DDS: a PoiArray published here arrives intact in another process."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ros_helpers import PythonChild, child_env, message_to_dict, wait_for

DISCOVERY_TIMEOUT = 15.0  # s; discovery of a late joiner takes up to ~3 s
MESSAGE_TIMEOUT = 15.0  # s

# A subscriber node in a separate Python process: prints READY once subscribed, then the first
# PoiArray it receives on `pois` as one JSON line, and exits.
ECHO_CHILD = """
import json, sys, time
import rclpy
from rclpy.signals import SignalHandlerOptions
from ftop_msgs.msg import PoiArray
from ros_helpers import message_to_dict

rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
node = rclpy.create_node("poi_echo")
received = []
node.create_subscription(PoiArray, "pois", received.append, 10)
print("READY", flush=True)
deadline = time.monotonic() + float(sys.argv[1])
while not received and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)
if received:
    print("MSG " + json.dumps(message_to_dict(received[0])), flush=True)
node.destroy_node()
rclpy.try_shutdown()
sys.exit(0 if received else 3)
"""


def make_poi_array():
    from ftop_msgs.msg import PoiArray, PointOfInterest
    from geometry_msgs.msg import Point

    message = PoiArray()
    message.header.stamp.sec = 1_700_000_123
    message.header.stamp.nanosec = 456_789_012
    message.header.frame_id = "map"
    # Values that a lossy conversion (float32, truncation, reordering) would not keep.
    message.pois = [
        PointOfInterest(
            id="tower-north",
            position=Point(x=12.5, y=-3.25, z=10.0),
            radius=2.0,
            process_noise=0.1,
            measurement_noise=1.0 / 3.0,
        ),
        PointOfInterest(
            id="bridge_pier_2",
            position=Point(x=-1e3, y=1e-9, z=0.0),
            radius=7.75,
            process_noise=2.5e-4,
            measurement_noise=123.456,
        ),
        PointOfInterest(
            id="ümlaut-poi",
            position=Point(x=0.1, y=0.2, z=-0.3),
            radius=0.5,
            process_noise=1e6,
            measurement_noise=1e-12,
        ),
    ]
    return message


def test_message_definitions_have_the_documented_fields():
    from ftop_msgs.msg import PoiArray, PointOfInterest

    assert PointOfInterest.get_fields_and_field_types() == {
        "id": "string",
        "position": "geometry_msgs/Point",
        "radius": "double",
        "process_noise": "double",
        "measurement_noise": "double",
    }
    assert PoiArray.get_fields_and_field_types() == {
        "header": "std_msgs/Header",
        "pois": "sequence<ftop_msgs/PointOfInterest>",
    }


def test_poi_array_round_trips_between_processes(ros_context):
    import rclpy
    from ftop_msgs.msg import PoiArray
    from rclpy.executors import SingleThreadedExecutor

    sent = make_poi_array()
    expected = message_to_dict(sent)
    assert len(expected["pois"]) == 3

    node = rclpy.create_node("poi_source", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    publisher = node.create_publisher(PoiArray, "pois", 10)
    try:
        child_timeout = str(DISCOVERY_TIMEOUT + MESSAGE_TIMEOUT)
        with PythonChild(["-c", ECHO_CHILD, child_timeout], env=child_env()) as child:
            child.wait_for_line(lambda line: line == "READY", timeout=DISCOVERY_TIMEOUT)
            wait_for(
                lambda: publisher.get_subscription_count() > 0,
                DISCOVERY_TIMEOUT,
                step=lambda: executor.spin_once(timeout_sec=0.05),
                what="the child's subscription",
            )

            # Matching is not symmetric: re-publish until the child has seen a message.
            def publish_and_spin():
                publisher.publish(sent)
                executor.spin_once(timeout_sec=0.1)

            line = wait_for(
                lambda: child.poll_line(lambda text: text.startswith("MSG ")),
                MESSAGE_TIMEOUT,
                step=publish_and_spin,
                what="the child to receive a PoiArray",
            )
            assert child.wait(timeout=10.0) == 0, child.describe()
    finally:
        executor.shutdown()
        node.destroy_node()

    received = json.loads(line[len("MSG ") :])
    assert received == expected
    assert received["pois"][2]["id"] == "ümlaut-poi"
    assert received["pois"][0]["measurement_noise"] == 1.0 / 3.0


def test_tests_import_the_installed_packages():
    # `make test` runs pytest against the pip-installed package, not the source tree.
    import ftop_msgs

    import ftop_core
    import ftop_ros

    repository = Path(__file__).resolve().parents[1]
    for module in (ftop_core, ftop_ros):
        source_dir = repository / module.__name__
        assert Path(module.__file__).resolve().parent != source_dir, module.__file__
    assert Path(ftop_msgs.__file__).resolve().is_relative_to(Path(sys.prefix).resolve())


def test_ftop_ros_is_registered_in_the_ament_index():
    import ament_index_python

    share = Path(ament_index_python.get_package_share_directory("ftop_ros"))
    assert (share / "package.xml").is_file()
    assert Path(ament_index_python.get_package_share_directory("ftop_msgs")).is_dir()
