"""planner_node follows the tracker's `state`: transitions only from what the vehicle flies.

Also one replan within the limits of a refusal, never a loop.

The installed planner_node in a subprocess; this process publishes the TrackerState a tracker
would (a real rclpy publisher, latched like tracker_node's) and reads the trajectories and
statuses over DDS. The tracker's own side (refusing, joining instead of jumping) is tested in
test_mavlink_flight.py and, with real autopilots, in test_system_sitl.py.
"""

from __future__ import annotations

import math
import time

import pytest
from planner_client import (
    _NAMESPACES,
    DISCOVERY_TIMEOUT,
    PLAN_TIMEOUT,
    Client,
    rclpy_context,
    start_planner,
)

from ftop_core.evaluation.scenario import paper_scenario
from ftop_core.planning.problem import save_problem
from ftop_core.planning.vehicle_limits import (
    VehicleLimitValues,
    check_limits,
    trajectory_usage,
)
from ftop_ros.conversions import trajectory_from_msg

# ArduCopter's defaults (../shared/sitl): WP_SPD 10, WP_ACC 2.5, ATC_ANGLE_MAX 30, PSC_JERK_NE 5
ARDUCOPTER = VehicleLimitValues("ardupilot", 10.0, 2.5, math.radians(30.0), 5.0)


@pytest.fixture(scope="module")
def context():
    yield from rclpy_context()


@pytest.fixture
def planner(context, tmp_path):
    """A planner of six paper POIs (v_max 16, a_max 17.3: the paper's) and its client."""
    path = tmp_path / "six.yaml"
    save_problem(paper_scenario(6, seed=1), path)
    namespace = f"/f{next(_NAMESPACES)}"
    client = Client(context, namespace)
    child = start_planner(f"problem_file:={path}", "tracker_state_timeout_s:=2.0",
                          namespace=namespace)
    yield child, client
    client.close()
    child.stop()


def tracker_state(phase: str, trajectory_id: int = 0, refused_id: int = 0, refused=()):
    from ftop_msgs.msg import TrackerState

    numbers = {"waiting": 0, "taking_off": 1, "joining": 2, "tracking": 3, "holding": 4,
               "refused": 5, "pilot": 6, "exiting": 7}
    return TrackerState(
        link_up=True, autopilot="ardupilot", mode="GUIDED", armed=True,
        phase=numbers[phase], phase_name=phase, trajectory_id=trajectory_id,
        message=f"test tracker: {phase}", refused_trajectory_id=refused_id,
        refused_quantities=[q for q, _, _ in refused],
        refused_values=[v for _, v, _ in refused],
        refused_limits=[limit for _, _, limit in refused],
    )


def publish_state(client: Client, message) -> None:
    client.wait(lambda: client.tracker_state.get_subscription_count() > 0, DISCOVERY_TIMEOUT,
                "the planner's state subscription")
    client.tracker_state.publish(message)


def spin_for(client: Client, seconds: float) -> None:
    """Let the planner answer for a while (to show that nothing more comes)."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        client.spin(0.05)


def ok_status(client: Client, trajectory_id: int):
    return client.status(lambda s: s.state == s.STATE_OK and s.trajectory_id == trajectory_id
                         and s.request_id > 0, PLAN_TIMEOUT, f"ok for trajectory {trajectory_id}")


def test_a_refused_trajectory_is_no_transition_source_and_is_replanned_once(planner):
    _, client = planner
    first = client.latest_trajectory()
    assert (first.v_max, first.a_max) == (16.0, 17.3)
    usage = trajectory_usage(trajectory_from_msg(first))
    refusal = [(v.quantity, v.trajectory_value, v.vehicle_limit)
               for v in check_limits(usage, ARDUCOPTER)]
    assert {q for q, _, _ in refusal} >= {"speed", "acceleration"}
    publish_state(client, tracker_state("refused", refused_id=first.trajectory_id,
                                        refused=refusal))
    second = client.trajectory_after(first.trajectory_id)
    # planned within the limits the refusal named, and flyable within them
    assert second.v_max <= 10.0 and second.a_max <= 2.5
    jerk_refused = any(q == "jerk" for q, _, _ in refusal)
    within = VehicleLimitValues("", 10.0, 2.5, math.radians(30.0), 5.0 if jerk_refused
                                else math.inf)
    assert check_limits(trajectory_usage(trajectory_from_msg(second)), within) == []
    # no transition from the refused trajectory: it starts when published
    assert second.transition_duration == 0.0 and not second.transition
    assert second.start_stamp == second.header.stamp
    status = ok_status(client, second.trajectory_id)
    assert status.source == "tracker" and "refused trajectory 1" in status.message
    assert status.transition_from_id == 0 and "refused" in status.transition_source
    assert status.v_max_source == "vehicle"
    # refused again: reported, never replanned in a loop
    count = len(client.statuses)
    publish_state(client, tracker_state("refused", refused_id=second.trajectory_id,
                                        refused=refusal))
    failed = client.status(lambda s: s.state == s.STATE_FAILED and s.source == "tracker",
                           PLAN_TIMEOUT, "the second refusal answered", since=count)
    assert "not replanning again" in failed.message
    spin_for(client, 3.0)
    assert max(t.trajectory_id for t in client.trajectories) == second.trajectory_id


def test_a_transition_starts_only_from_a_trajectory_the_vehicle_tracks(planner):
    _, client = planner
    first = client.latest_trajectory()
    # no tracker state yet: as a planner alone, from the published trajectory
    client.call_replan()
    second = client.trajectory_after(first.trajectory_id)
    assert second.transition_duration > 0
    status = ok_status(client, second.trajectory_id)
    assert status.transition_from_id == first.trajectory_id
    assert "no tracker state" in status.transition_source
    # the tracker tracks trajectory 2: the next one starts from it
    publish_state(client, tracker_state("tracking", trajectory_id=second.trajectory_id))
    spin_for(client, 0.5)
    client.call_replan()
    third = client.trajectory_after(second.trajectory_id)
    assert third.transition_duration > 0
    status = ok_status(client, third.trajectory_id)
    assert status.transition_from_id == second.trajectory_id
    assert status.transition_source == f"trajectory {second.trajectory_id} (tracked)"
    # the vehicle holds (e.g. the trajectory went stale): no transition from what is not flown
    publish_state(client, tracker_state("holding"))
    spin_for(client, 0.5)
    client.call_replan()
    fourth = client.trajectory_after(third.trajectory_id)
    assert fourth.transition_duration == 0.0 and fourth.start_stamp == fourth.header.stamp
    status = ok_status(client, fourth.trajectory_id)
    assert status.transition_from_id == 0 and "holding" in status.transition_source
    # tracking again, but the state grows older than tracker_state_timeout_s (2 s)
    publish_state(client, tracker_state("tracking", trajectory_id=fourth.trajectory_id))
    spin_for(client, 2.5)
    client.call_replan()
    fifth = client.trajectory_after(fourth.trajectory_id)
    status = ok_status(client, fifth.trajectory_id)
    assert fifth.transition_duration == 0.0 and status.transition_from_id == 0
    assert "old" in status.transition_source
