"""planner_node with zones: from the problem file and from the `zones` topic, real rclpy.

The installed planner_node runs in a subprocess; this process publishes ftop_msgs/Zones and
checks every received loop (evaluated from the message alone, tests/planner_checks.py) against
the zones by dense sampling, and the RViz markers of the zones.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import yaml
from planner_checks import loop_positions
from planner_client import (
    _NAMESPACES,
    DISCOVERY_TIMEOUT,
    PLAN_TIMEOUT,
    Client,
    rclpy_context,
    start_planner,
)
from test_zones import CIRCLE, _allowed_distance

from ftop_core.planning.zones import KeepOut, Zones


@pytest.fixture(scope="module")
def module_context():
    yield from rclpy_context()


@pytest.fixture
def planner(module_context, tmp_path):
    started = []

    def start(layout):
        path = tmp_path / f"zones{len(started)}.yaml"
        path.write_text(yaml.safe_dump(copy.deepcopy(layout)))
        namespace = f"/z{next(_NAMESPACES)}"
        client = Client(module_context, namespace)
        child = start_planner(f"problem_file:={path}", namespace=namespace)
        started.append((child, client))
        return client

    yield start
    for child, client in started:
        client.close()
        child.stop()


def _closest(message, layout):
    times = np.arange(0.0, message.period, 0.002)
    return float(_allowed_distance(loop_positions(message, times)[:, :2], layout).min())


def test_zones_from_the_file_and_the_topic_are_kept_clear_and_drawn(planner):
    from ftop_msgs.msg import Zones as ZonesMsg

    from ftop_ros.conversions import trajectory_from_msg, zones_to_msg

    client = planner(CIRCLE)
    first = client.latest_trajectory()
    assert _closest(first, CIRCLE) >= 2.0 * (1 - 1e-6)  # clearance_m default 2 m
    ok = client.ok_for(1)
    assert "zones: clearance" in ok.message and "keep-out zones" in ok.message
    client.wait(lambda: any(m.ns == "zones" for a in client.markers for m in a.markers),
                DISCOVERY_TIMEOUT, "zone markers")

    # a ground station adds a keep-out on the link north -> east: a replan that avoids both
    publisher = client.node.create_publisher(ZonesMsg, "zones", 10)
    client.wait(lambda: publisher.get_subscription_count() > 0, DISCOVERY_TIMEOUT,
                "the planner's zones subscription")
    added = Zones(keep_out=(KeepOut("mast", center=(30.0, 0.0), radius=8.0),
                            KeepOut("crane", polygon=((43.0, 18.0), (49.0, 18.0), (49.0, 28.0),
                                                      (43.0, 28.0)))),
                  clearance_m=1.5)
    publisher.publish(zones_to_msg(added))
    second = client.trajectory_after(first.trajectory_id)
    layout = dict(CIRCLE, clearance_m=1.5, keep_out=[
        {"id": "mast", "center": [30, 0], "radius": 8.0},
        {"id": "crane", "polygon": [[43, 18], [49, 18], [49, 28], [43, 28]]}])
    assert _closest(second, layout) >= 1.5 * (1 - 1e-6)
    assert _closest(first, layout) < 0  # the first loop crosses the new zone
    # a transition into the new loop is published only if it keeps clear too
    prefixed = trajectory_from_msg(second)
    if prefixed.transition_duration > 0:
        times = np.linspace(0.0, prefixed.transition_duration, 20000)
        xy = prefixed.sample(times).position[:, :2]
        assert _allowed_distance(xy, layout).min() >= 1.5 * (1 - 1e-6)
    status = client.status(lambda s: s.state == s.STATE_OK and s.trajectory_id ==
                           second.trajectory_id, PLAN_TIMEOUT, "ok of the zones replan")
    assert status.source == "zones"
    assert "from the Zones of request" in status.message
    if prefixed.transition_duration == 0:
        assert "transitions are not planned around zones yet" in status.message

    # zones that leave a POI nothing: rejected, the trajectory in force stays
    bad = Zones(keep_out=(KeepOut("pond", center=(0.0, 0.0), radius=9.0),))
    count = len(client.statuses)
    publisher.publish(zones_to_msg(bad))
    failed = client.status(lambda s: s.state == s.STATE_FAILED, PLAN_TIMEOUT,
                           "the rejection", since=count)
    assert "rejected Zones" in failed.message and "wholly inside keep_out[0]" in failed.message
    assert max(t.trajectory_id for t in client.trajectories) == second.trajectory_id

    # an empty message removes the zones: the straight loop crosses the mast again
    publisher.publish(zones_to_msg(None))
    third = client.trajectory_after(second.trajectory_id)
    assert _closest(third, CIRCLE) < 0
    assert not math.isnan(third.period)
