"""Bounded problem-file loading for nodes (ftop_ros.problem_loading): real child processes."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import pytest

from ftop_core.errors import PlanCancelled
from ftop_core.evaluation.scenario import paper_scenario
from ftop_core.planning.problem import ProblemError, save_problem
from ftop_ros.problem_loading import check_problem_path, load_problem_file

BOMB = (
    "sampling: {rate_hz: 1.0}\nvehicle: {v_max: 16.0, a_max: 17.3, altitude: 20.0}\npois:\n"
    "  - {id: p0, position: [0, 0, 20], radius: 1, process_noise: 1, measurement_noise: 1}\n"
    "  - {id: p1, position: [&a0 [l,l,l,l,l,l,l,l,l,l], "
    + ", ".join(f"&a{i} [" + ",".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, 10))
    + "], radius: 1, process_noise: 1, measurement_noise: 1}\n"
)


def test_a_valid_file_loads_as_the_same_problem(tmp_path):
    problem = paper_scenario(7, seed=4)
    save_problem(problem, tmp_path / "p.yaml")
    assert load_problem_file(str(tmp_path / "p.yaml"), timeout_s=30) == problem


@pytest.mark.parametrize(
    ("content", "words"),
    [
        (b"pois: " + b"[" * 5000 + b"]" * 5000, "nesting depth"),
        (bytes(range(256)) * 8, "not UTF-8"),
        (b"", "empty"),
        (BOMB.encode(), "aliases expanded"),
        (b"sampling: {rate_hz: 1.0\n", "p.yaml"),
    ],
)
def test_bad_files_give_one_error_naming_the_file(tmp_path, content, words):
    path = tmp_path / "p.yaml"
    path.write_bytes(content)
    with pytest.raises(ProblemError) as caught:
        load_problem_file(str(path), timeout_s=30)
    assert words in str(caught.value) and str(path) in str(caught.value)
    assert len(str(caught.value)) < 3000


def big_problem(path: Path, count: int = 30_000) -> Path:
    """A valid problem file of ``count`` POIs on a grid (about 3 MB): slow enough to parse."""
    lines = ["sampling: {rate_hz: 1.0}", "vehicle: {v_max: 10.0, a_max: 5.0, altitude: 10.0}",
             "pois:"]
    lines += [f"  - {{id: p{i}, position: [{20 * (i % 150)}, {20 * (i // 150)}, 0.0], "
              f"radius: 5.0, process_noise: 0.5, measurement_noise: 1.0}}" for i in range(count)]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_a_slow_file_is_stopped_by_the_time_limit(tmp_path):
    path = big_problem(tmp_path / "big.yaml")
    began = time.monotonic()
    with pytest.raises(ProblemError, match="longer than 0.05 s"):
        load_problem_file(str(path), timeout_s=0.05)
    assert time.monotonic() - began < 10.0


def test_the_memory_limit_ends_a_loader_that_grows(tmp_path):
    path = big_problem(tmp_path / "big.yaml")
    with pytest.raises(ProblemError, match="big.yaml: cannot load: needs more than 20 MB"):
        load_problem_file(str(path), timeout_s=60.0, memory_bytes=20 * 1024 * 1024)


def test_stop_kills_the_loader(tmp_path):
    path = big_problem(tmp_path / "big.yaml")
    stop = threading.Event()
    threading.Timer(0.05, stop.set).start()
    began = time.monotonic()
    with pytest.raises(PlanCancelled):
        load_problem_file(str(path), timeout_s=60.0, stop=stop)
    assert time.monotonic() - began < 10.0


def test_the_cheap_checks(tmp_path):
    with pytest.raises(ProblemError, match="cannot read: No such file"):
        check_problem_path(str(tmp_path / "missing.yaml"))
    with pytest.raises(ProblemError, match="not a regular file"):
        check_problem_path(str(tmp_path))
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(ProblemError, match="not a regular file"):
        check_problem_path(str(fifo))  # opening it would block
    big = tmp_path / "big.yaml"
    big.write_bytes(b" " * 2000)
    with pytest.raises(ProblemError, match="larger than the 1000 bytes"):
        check_problem_path(str(big), max_bytes=1000)
    check_problem_path(str(Path(__file__)))


def test_planner_node_refuses_a_fleet_instead_of_flying_one_vehicle_of_it(tmp_path):
    from dataclasses import replace

    from ftop_core.planning.problem import Fleet, FleetVehicle
    from ftop_ros.problem_loading import check_single_vehicle

    problem = paper_scenario(4, seed=0)
    check_single_vehicle(problem, "p.yaml")  # no fleet: planned as today
    one = replace(problem, fleet=Fleet((FleetVehicle("uav1", "/uav1"),)))
    check_single_vehicle(one, "p.yaml")  # a fleet of one plain vehicle is that vehicle
    two = replace(problem, fleet=Fleet((FleetVehicle("uav1", "/uav1"),
                                        FleetVehicle("uav2", "/uav2"))))
    with pytest.raises(ProblemError, match=r"p\.yaml: fleet: 2 vehicles; planner_node plans one"):
        check_single_vehicle(two, "p.yaml")
    faster = replace(problem, fleet=Fleet((FleetVehicle("uav1", "/uav1", v_max=3.0),)))
    with pytest.raises(ProblemError, match=r"fleet.vehicles\[0\]: v_max of a fleet's vehicle"):
        check_single_vehicle(faster, "p.yaml")
    # and the node's loader applies it to a file
    path = tmp_path / "fleet.yaml"
    save_problem(two, path)
    loaded = load_problem_file(str(path), timeout_s=30.0)
    with pytest.raises(ProblemError, match="2 vehicles"):
        check_single_vehicle(loaded, str(path))
