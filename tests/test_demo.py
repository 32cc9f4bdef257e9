"""The end-to-end flight of `make demo`, short: every node a process, DDS and MAVLink between them.

One loop of a three-POI scenario flown by sitl_vehicle through tracker_node, planned by
planner_node, estimated by estimator_node from synthetic_field's measurements; the demo's
report must say the mission met its plan, and nothing may be left running. A second run is
interrupted with SIGINT mid-flight: exit 130, every process stopped.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from ros_helpers import PythonChild, child_env

REPOSITORY = Path(__file__).resolve().parents[1]
SMALL = REPOSITORY / "config" / "scenarios" / "demo_small.yaml"
NODES = ("sitl_vehicle", "tracker_node", "planner_node", "estimator_node", "synthetic_field")


def demo_command(output: Path, *extra: str) -> list[str]:
    path = shutil.which("ftop_demo", path=str(Path(sys.executable).parent))
    assert path, "ftop_demo is not installed next to this interpreter (run `make install`)"
    return [path, "--scenario", str(SMALL), "--replan", "none", "--loops-before-replan", "1",
            "--output", str(output), "--timeout", "240", "--progress-interval", "10", *extra]


def demo_env(token: str) -> dict[str, str]:
    """The children's environment, marked with ``token``.

    Every process the demo starts inherits it, so that what it leaves behind is found even
    after re-parenting, and other ftop processes on the machine (a concurrent test lane) are
    not mistaken for its own.
    """
    return {**child_env(), "FTOP_TEST_DEMO_TOKEN": token}


def running_nodes(token: str) -> list[str]:
    """Command lines of the ftop node processes whose environment carries ``token``."""
    marker = f"FTOP_TEST_DEMO_TOKEN={token}".encode()
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or entry.name == str(os.getpid()):
            continue
        try:
            command = (entry / "cmdline").read_bytes().split(b"\0")
            environment = (entry / "environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if marker not in environment:
            continue
        if any(Path(part.decode(errors="replace")).name in NODES for part in command[:2]):
            found.append(" ".join(part.decode(errors="replace") for part in command))
    return found


@pytest.fixture
def token(tmp_path) -> str:
    return f"{os.getpid()}-{time.monotonic_ns()}-{tmp_path.name}"


def test_one_loop_of_a_small_mission_meets_its_plan(tmp_path, token):
    output = tmp_path / "demo"
    result = subprocess.run(demo_command(output), env=demo_env(token), capture_output=True,
                            text=True, timeout=300)
    text = result.stdout + result.stderr
    assert result.returncode == 0, text
    assert "the mission met its plan" in text and "[demo]" in text
    report = json.loads((output / "report.json").read_text())
    assert report["met_plan"] is True and report["failures"] == []
    assert len(report["loops"]) >= 1 and all(loop["coverage"] == 1.0
                                             for loop in report["loops"])
    assert report["tracking_rms_m"] < 1.0
    assert report["worst_ratio"] <= 1.05
    assert report["nees"] is not None and report["nees"]["passed"]
    assert all(code == 0 for code in report["process_exit_codes"].values()), report
    assert (output / "mission.png").read_bytes()[:4] == b"\x89PNG"
    assert "[tracker]" in (output / "processes.log").read_text()
    assert running_nodes(token) == []


def test_sigint_stops_every_process_and_exits_130(tmp_path, token):
    output = tmp_path / "demo"
    with PythonChild.from_command(demo_command(output), env=demo_env(token)) as demo:
        demo.wait_for_line(lambda line: "taking_off" in line or "joining" in line
                           or "tracking" in line, timeout=120)
        demo.process.send_signal(signal.SIGINT)
        code = demo.wait(timeout=60)
        assert code == 130, demo.describe()
    deadline = time.monotonic() + 10
    while running_nodes(token) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert running_nodes(token) == []
