"""The end-to-end flight of `make demo`, short: every node a process, DDS and MAVLink between them.

One loop of a three-POI scenario flown by sitl_vehicle through tracker_node, planned by
planner_node, estimated by estimator_node from synthetic_field's measurements; the demo's
report must say the mission met its plan, and nothing may be left running. Its flight record
(``<output>/bag``, written by recorder_node) is read back by Foxglove's ``mcap`` library, an
independent reader: every topic's count and type; ``ftop report`` on it prints and writes the
demo's own report; and the same messages rewritten in the layout ``ros2 bag record`` writes
(raw .msg texts as schemas, zstd chunks, the mcap library's writer) give the same report. A
second run is interrupted with SIGINT mid-flight: exit 130, every process stopped, the record
closed.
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
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from ros_helpers import PythonChild, child_env
from rosbag2_layout import rewrite_as_ros2_bag_record

from ftop_core.records.topics import MISSION_TOPICS

REPOSITORY = Path(__file__).resolve().parents[1]
SMALL = REPOSITORY / "config" / "scenarios" / "demo_small.yaml"
NODES = ("sitl_vehicle", "tracker_node", "planner_node", "estimator_node", "synthetic_field",
         "recorder_node")
#: What a one-loop demo without a replan publishes (pois: only sent at a replan).
DEMO_TOPICS = {("/" + t.name.lstrip("/")) for t in MISSION_TOPICS} - {"/pois"}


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


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """One demo run: (output directory, its stdout + stderr, exit status, token)."""
    output = tmp_path_factory.mktemp("demo") / "demo"
    token = f"{os.getpid()}-{time.monotonic_ns()}-flown"
    result = subprocess.run(demo_command(output), env=demo_env(token), capture_output=True,
                            text=True, timeout=300)
    return output, result.stdout + result.stderr, result.returncode, token


def report_block(text: str) -> str:
    """The report's lines in a console output (from 'mission report' to the verdict)."""
    lines = text.splitlines()
    start = lines.index("mission report")
    end = next(k for k in range(start, len(lines)) if lines[k].startswith("  verdict: "))
    return "\n".join(lines[start:end + 1])


def test_one_loop_of_a_small_mission_meets_its_plan(flown):
    output, text, code, token = flown
    assert code == 0, text
    assert "the mission met its plan" in text and "[demo]" in text
    report = json.loads((output / "report.json").read_text())
    assert report["met_plan"] is True and report["failures"] == []
    assert len(report["loops"]) >= 1 and all(loop["coverage"] == 1.0
                                             for loop in report["loops"])
    assert report["tracking_rms_m"] < 1.0
    assert report["worst_ratio"] <= 1.05
    assert report["nees"] is not None and report["nees"]["passed"]
    assert all(code == 0 for code in report["process_exit_codes"].values()), report
    assert set(report["process_exit_codes"]) >= {"recorder", "tracker", "planner"}
    assert (output / "mission.png").read_bytes()[:4] == b"\x89PNG"
    assert "[tracker]" in (output / "processes.log").read_text()
    assert running_nodes(token) == []


def test_the_record_holds_every_topic_as_an_independent_reader_counts_it(flown):
    output, text, code, _ = flown
    bag = output / "bag"
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    listed = {t["topic_metadata"]["name"]: (t["topic_metadata"]["type"], t["message_count"])
              for t in info["topics_with_message_count"]}
    (mcap_file,) = [bag / name for name in info["relative_file_paths"]]
    with mcap_file.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        indexed = {c.topic: (summary.schemas[c.schema_id].name,
                             summary.statistics.channel_message_counts[i])
                   for i, c in summary.channels.items()}
        counted: dict[str, int] = {}
        stamps: dict[str, list[int]] = {}
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            counted[channel.topic] = counted.get(channel.topic, 0) + 1
            stamps.setdefault(channel.topic, []).append(message.log_time)
            if channel.topic == "/state":
                assert decoded.phase_name in ("waiting", "taking_off", "joining", "tracking",
                                              "holding", "exiting")
    types = {"/" + t.name.lstrip("/"): t.type for t in MISSION_TOPICS}
    assert set(listed) == DEMO_TOPICS, sorted(set(listed) ^ DEMO_TOPICS)
    assert indexed == listed
    assert counted == {topic: count for topic, (_, count) in listed.items()}
    assert all(types[topic] == kind for topic, (kind, _) in listed.items())
    assert all(count > 0 for _, count in listed.values()), listed
    assert info["message_count"] == sum(counted.values())
    # every pose the tracker sent while the demo ran: about the 25 Hz telemetry rate
    pose_span = (stamps["/pose"][-1] - stamps["/pose"][0]) * 1e-9
    assert counted["/pose"] > 15 * pose_span, (counted["/pose"], pose_span)


def test_ftop_report_of_the_record_is_the_demos_report(flown, tmp_path):
    output, text, code, _ = flown
    assert code == 0, text
    ftop = Path(sys.executable).parent / "ftop"
    result = subprocess.run([str(ftop), "report", str(output / "bag"), "--min-loops", "1",
                             "-o", str(tmp_path / "r.json"), "--plot", str(tmp_path / "m.png")],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result
    assert report_block(result.stdout) == report_block(text)
    demo = json.loads((output / "report.json").read_text())
    demo.pop("process_exit_codes")
    again = json.loads((tmp_path / "r.json").read_text())
    assert again.pop("record") == demo.pop("record") == str(output / "bag")
    assert again == demo
    assert (tmp_path / "m.png").read_bytes()[:4] == b"\x89PNG"


def test_a_record_in_ros2_bag_records_layout_gives_the_same_report(flown, tmp_path):
    output, text, code, _ = flown
    assert code == 0, text
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Char

    converted = tmp_path / "rosbag2_layout"
    # and a topic ros2 bag record -a catches besides the mission's (one rosbags hashes wrongly)
    rewrite_as_ros2_bag_record(output / "bag", converted, extra=[
        ("/chatter", "std_msgs/msg/Char", 1, serialize_message(Char(data=65)))])
    with next(converted.glob("*.mcap")).open("rb") as stream:
        schemas = make_reader(stream).get_summary().schemas.values()
        state = next(s for s in schemas if s.name == "ftop_msgs/msg/TrackerState")
        assert b"# MAVLink link to the vehicle" in state.data  # the raw text, comments and all
    ftop = Path(sys.executable).parent / "ftop"
    result = subprocess.run([str(ftop), "report", str(converted), "--min-loops", "1"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result
    assert report_block(result.stdout) == report_block(text)


def test_sigint_stops_every_process_and_exits_130(tmp_path, token):
    output = tmp_path / "demo"
    with PythonChild.from_command(demo_command(output), env=demo_env(token)) as demo:
        demo.wait_for_line(lambda line: "taking_off" in line or "joining" in line
                           or "tracking" in line, timeout=120)
        demo.process.send_signal(signal.SIGINT)
        code = demo.wait(timeout=60)
        assert code == 130, demo.describe()
    # the recorder was stopped like every node: its record is closed and readable
    from ftop_core.records.bag import record_topics

    assert "/state" in record_topics(output / "bag")
    deadline = time.monotonic() + 10
    while running_nodes(token) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert running_nodes(token) == []
