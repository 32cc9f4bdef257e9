"""Fuzzing a running planner_node: random messages, parameter calls and files, then it must work.

For FUZZ_SECONDS, random actions from this process against the installed planner_node in
another process, over real DDS: PoiArrays with random counts, ids, numbers (0, -0, tiny, huge,
NaN, inf, ordinary values of every scale) and frames; VehicleLimits with random fields; raw
SetParameters requests with random names, ParameterValue types (valid or not) and values;
typed parameter sets of random values; problem files that are binary, empty, deeply nested,
alias bombs or random YAML; replan, get, describe and list calls. Afterwards the node must be
running, have answered every request, have given every rejection a request number, and plan a
valid POI set it is sent.

The seed is random per run (printed on failure); FTOP_FUZZ_SEED=N repeats a run.
"""

from __future__ import annotations

import math
import os
import random
import string
import time

import pytest
from planner_client import (
    DISCOVERY_TIMEOUT,
    PLAN_TIMEOUT,
    Client,
    poi_array,
    rclpy_context,
    start_planner,
)

from ftop_core.evaluation.scenario import paper_scenario
from ftop_core.planning.problem import save_problem


@pytest.fixture(scope="module")
def module_context():
    yield from rclpy_context()


FUZZ_SECONDS = 25.0
MAX_OUTSTANDING = 6  # requests in flight
ANSWER_TIMEOUT = 30.0  # s for every outstanding request once the fuzzing stops

NUMBERS = [0.0, -0.0, 1.0, -1.0, 5e-324, 1e-300, 1e-12, 0.5, 10.0, 40.0, 1e6, 1e12, 1e30,
           1e300, -1e300, math.nan, math.inf, -math.inf, 2.0**63]
PARAMETER_NAMES = ["v_max", "a_max", "j_max", "sampling_rate_hz", "altitude", "frame_id",
                   "problem_file", "planning_budget_s", "area_half_size_m", "path_spacing_s",
                   "observations_method", "tour_seed", "knot_spacing_s", "use_vehicle_limits",
                   "max_pois", "problem_file_timeout_s", "use_sim_time", "", "no_such",
                   "v_max/", "x" * 300]


def _number(rng: random.Random) -> float:
    if rng.random() < 0.5:
        return rng.choice(NUMBERS)
    return rng.uniform(-1, 1) * 10.0 ** rng.randint(-6, 9)


def _text(rng: random.Random) -> str:
    kind = rng.randrange(6)
    if kind == 0:
        return ""
    if kind == 1:
        return "x" * rng.choice([1, 100, 20000])
    if kind == 2:
        return "".join(rng.choice("äöü€\u202e\t\n\"'{}[]:*&!%") for _ in range(rng.randint(1, 20)))
    return "".join(rng.choice(string.ascii_letters) for _ in range(rng.randint(1, 8)))


def _poi_array(rng: random.Random, stamp: int):
    from ftop_msgs.msg import PoiArray, PointOfInterest
    from geometry_msgs.msg import Point

    if rng.random() < 0.3:  # near-valid: a real scenario with one field spoiled, or none
        message = poi_array(paper_scenario(rng.randint(2, 8), seed=rng.randint(0, 10**6)))
        if message.pois and rng.random() < 0.7:
            poi = rng.choice(message.pois)
            field = rng.choice(["radius", "process_noise", "measurement_noise", "x", "y", "z",
                                "id"])
            if field in ("x", "y", "z"):
                setattr(poi.position, field, _number(rng))
            elif field == "id":
                poi.id = _text(rng)
            else:
                setattr(poi, field, _number(rng))
    else:
        message = PoiArray(pois=[
            PointOfInterest(
                id=_text(rng) if rng.random() < 0.3 else f"p{k}",
                position=Point(x=_number(rng), y=_number(rng), z=_number(rng)),
                radius=_number(rng), process_noise=_number(rng),
                measurement_noise=_number(rng),
            )
            for k in range(rng.choice([0, 1, 2, 3, 5, 20, 60]))
        ])
    message.header.frame_id = rng.choice(["map", "map", "", "odom", _text(rng)])
    message.header.stamp.sec, message.header.stamp.nanosec = 7, stamp
    return message


def _raw_parameter(rng: random.Random):
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.msg import ParameterValue

    value = ParameterValue(type=rng.choice([0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 42, 200, 255]))
    value.bool_value = rng.random() < 0.5
    value.integer_value = rng.choice([0, 1, 10, -1, 2**31, -(2**63), 2**63 - 1])
    value.double_value = _number(rng)
    value.string_value = _text(rng)
    value.double_array_value = [_number(rng) for _ in range(rng.randint(0, 3))]
    value.string_array_value = [_text(rng) for _ in range(rng.randint(0, 2))]
    return ParameterMsg(name=rng.choice(PARAMETER_NAMES), value=value)


def _files(folder) -> list[str]:
    paths = {
        "binary.yaml": bytes(range(256)) * 40,
        "empty.yaml": b"",
        "deep.yaml": b"pois: " + b"[" * 4000 + b"]" * 4000,
        "tags.yaml": b"sampling: {rate_hz: !!float abc}\nvehicle: !!int 1.5\npois: []\n",
        "bomb.yaml": (
            "sampling: {rate_hz: 1.0}\nvehicle: {v_max: 16.0, a_max: 17.3, altitude: 20.0}\n"
            "pois:\n  - {id: p0, position: [0, 0, 20], radius: 1, process_noise: 1, "
            "measurement_noise: 1}\n  - {id: p1, position: [&a0 [l,l,l,l,l,l,l,l,l,l], "
            + ", ".join(f"&a{i} [" + ",".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, 9))
            + "], radius: 1, process_noise: 1, measurement_noise: 1}\n"
        ).encode(),
        "huge_numbers.yaml": (
            b"sampling: {rate_hz: 1e30}\nvehicle: {v_max: 1e-6, a_max: 17.3, altitude: 1e30}\n"
            b"pois:\n  - {id: a, position: [1e12, 0, 20], radius: 10, process_noise: 1e300, "
            b"measurement_noise: 1e30}\n  - {id: b, position: [0, 0, 20], radius: 10, "
            b"process_noise: 0.5, measurement_noise: 40}\n"
        ),
    }
    out = []
    for name, data in paths.items():
        path = folder / name
        path.write_bytes(data)
        out.append(str(path))
    return out


def test_planner_node_survives_random_inputs_and_still_plans(module_context, tmp_path):
    seed = int(os.environ.get("FTOP_FUZZ_SEED", random.SystemRandom().randrange(10**9)))
    rng = random.Random(seed)
    good = paper_scenario(4, seed=3)
    save_problem(good, tmp_path / "good.yaml")
    bad_files = _files(tmp_path)
    planner = start_planner(f"problem_file:={tmp_path / 'good.yaml'}", "max_pois:=50",
                            "problem_file_timeout_s:=3.0", namespace="/fuzz")
    client = Client(module_context, namespace="/fuzz")
    failures: list[str] = []
    try:
        client.latest_trajectory()
        from ftop_msgs.msg import VehicleLimits
        from rcl_interfaces.srv import (
            DescribeParameters,
            GetParameters,
            ListParameters,
            SetParameters,
        )
        from rclpy.parameter import Parameter
        from std_srvs.srv import Trigger

        describe, get, listing = client.describe, client.raw_get, client.listing
        for service in (describe, get, listing, client.raw_set, client.replan):
            assert service.wait_for_service(timeout_sec=DISCOVERY_TIMEOUT)
        client.wait(lambda: client.pois.get_subscription_count() > 0, DISCOVERY_TIMEOUT,
                    "pois subscription")
        futures: list = []  # (sent at, future)

        def track(future, what: str = "") -> None:
            futures.append((time.monotonic(), future, what))

        actions = 0
        began = time.monotonic()
        while time.monotonic() - began < FUZZ_SECONDS:
            # A client with a few requests in flight at a time (service queues are 10 deep:
            # a flood beyond them is dropped by DDS, not by the node).
            outstanding = [sent for sent, f, _ in futures if not f.done()]
            if len(outstanding) >= MAX_OUTSTANDING:
                if time.monotonic() - outstanding[0] > ANSWER_TIMEOUT:
                    failures.append(f"a request unanswered for {ANSWER_TIMEOUT} s")
                    break
                client.spin(0.01)
                continue
            action = rng.random()
            if action < 0.45:
                client.pois.publish(_poi_array(rng, actions))
            elif action < 0.6:
                raw = [_raw_parameter(rng) for _ in range(rng.randint(1, 3))]
                track(client.raw_set.call_async(SetParameters.Request(parameters=raw)),
                      f"raw set_parameters {[(p.name[:20], p.value.type) for p in raw]}")
            elif action < 0.7:
                name = rng.choice(PARAMETER_NAMES[:16])
                value = rng.choice([_number(rng), rng.choice([0, 1, 10, -5, 2**40]),
                                    _text(rng), True, rng.choice(bad_files), "exact", "gka"])
                if isinstance(value, float) and not math.isfinite(value) and rng.random() < 0.5:
                    value = 12.0
                track(client.raw_set.call_async(SetParameters.Request(
                    parameters=[Parameter(name, value=value).to_parameter_msg()])),
                      f"set {name[:20]}={str(value)[:40]}")
            elif action < 0.78:
                client.limits.publish(VehicleLimits(
                    autopilot=_text(rng)[:50], v_max=abs(_number(rng)), a_max=abs(_number(rng)),
                    lean_angle_max=_number(rng), j_max=_number(rng)))
            elif action < 0.85:
                track(client.replan.call_async(Trigger.Request()), "replan")
            elif action < 0.9:
                names = [rng.choice(PARAMETER_NAMES) for _ in range(rng.randint(0, 3))]
                track(describe.call_async(DescribeParameters.Request(names=names)), "describe")
                track(get.call_async(GetParameters.Request(names=names)), "get")
            elif action < 0.93:
                track(listing.call_async(ListParameters.Request(
                    prefixes=[_text(rng)], depth=rng.choice([0, 1, 2**63 - 1]))), "list")
            else:
                track(client.raw_set.call_async(SetParameters.Request(parameters=[Parameter(
                    "problem_file", value=rng.choice(bad_files)).to_parameter_msg()])),
                    "set problem_file")
            actions += 1
            client.spin(rng.choice([0.0, 0.0, 0.01, 0.05]))
            if not planner.alive():
                failures.append(f"planner_node died after {actions} actions")
                break
        deadline = time.monotonic() + ANSWER_TIMEOUT
        while not all(f.done() for _, f, _ in futures) and time.monotonic() < deadline:
            client.spin()
        unanswered = [f"{what} (sent {sent - began:.1f} s)" for sent, f, what in futures
                      if not f.done()]
        if unanswered:
            failures.append(f"{len(unanswered)} of {len(futures)} requests unanswered: "
                            f"{unanswered[:5]}")
        assert planner.alive(), planner.describe()
        rejected = [s for s in client.statuses if s.state == s.STATE_FAILED]
        if any(s.request_id == 0 for s in rejected):
            failures.append("a failed status without a request number")
        # Back to a sane configuration; then a valid POI set must be planned.
        results = client.set(v_max=16.0, a_max=17.3, j_max=0.0, sampling_rate_hz=1.0,
                             altitude=20.0, use_vehicle_limits=False, planning_budget_s=2.0,
                             area_half_size_m=10000.0, knot_spacing_s=0.1, tour_seed=0,
                             observations_method="exact", use_sim_time=False)
        if not all(r.successful for r in results):
            failures.append(f"resetting parameters failed: {[r.reason for r in results]}")
        latest = max((t.trajectory_id for t in client.trajectories), default=0)
        client.publish_pois(poi_array(good, stamp_ns=999))
        planned = client.trajectory_after(latest, timeout=PLAN_TIMEOUT)
        if sorted(planned.poi_ids) != sorted(good.ids):
            # a trajectory of an earlier fuzzed input finished first: wait for ours
            planned = client.wait(lambda: next((t for t in client.trajectories if sorted(
                t.poi_ids) == sorted(good.ids) and t.trajectory_id > latest), None),
                PLAN_TIMEOUT, "the valid POI set's trajectory")
        ids = sorted(t.trajectory_id for t in client.trajectories)
        if ids != list(range(ids[0], ids[-1] + 1)):
            failures.append(f"trajectory ids with gaps: {ids}")
    except Exception as error:  # noqa: BLE001 - report the seed with any failure
        pytest.fail(f"FTOP_FUZZ_SEED={seed}: {type(error).__name__}: {error}\n"
                    f"{planner.describe()}")
    finally:
        client.close()
        planner.stop()
    assert not failures, f"FTOP_FUZZ_SEED={seed}: {failures}\n{planner.describe()}"
    assert actions > 100
