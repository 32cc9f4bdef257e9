"""Flight records: written by ftop_core.records.writer, read back by two independent readers.

Messages are serialised by rclpy itself (the bytes a raw subscription delivers; no node, no
DDS), stored by the writer (rosbags), and read back by Foxglove's ``mcap`` library with its
ROS 2 decoder (``mcap-ros2-support``), which knows no ROS package: only the definitions
embedded in the record. Broken records (cut short, without metadata.yaml, storage missing,
bytes overwritten, a needed topic absent) must give one clear error naming what is wrong.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbag2_layout import rewrite_as_ros2_bag_record

from ftop_core.records.bag import (
    RecordedTopicInfo,
    RecordError,
    read_messages,
    record_topics,
)
from ftop_core.records.mission import mission_namespace, mission_record
from ftop_core.records.topics import LATCHED, MISSION_TOPICS, topic_by_name
from ftop_core.records.writer import RecordWriter, mission_typestore

SHARE = Path(sys.prefix) / "share"


def share_dir(package: str) -> Path | None:
    path = SHARE / package
    return path if path.is_dir() else None


def serialize(message) -> bytes:
    from rclpy.serialization import serialize_message

    return serialize_message(message)


def pose(stamp_s: int, x: float):
    from geometry_msgs.msg import PoseStamped

    message = PoseStamped()
    message.header.stamp.sec = stamp_s
    message.header.frame_id = "map"
    message.pose.position.x = x
    message.pose.orientation.w = 1.0
    return message


def state(stamp_s: int, phase: str):
    from ftop_msgs.msg import TrackerState

    message = TrackerState(phase_name=phase, link_up=True, mode="GUIDED",
                           refused_quantities=["speed"], refused_values=[12.5],
                           refused_limits=[10.0])
    message.header.stamp.sec = stamp_s
    return message


@pytest.fixture(scope="module")
def typestore():
    return mission_typestore([t.type for t in MISSION_TOPICS], share_dir)


def write_record(path: Path, typestore, messages) -> None:
    """messages: (topic, row name, log time ns, rclpy message)."""
    writer = RecordWriter(path, typestore)
    for topic, name, log_time, message in messages:
        row = topic_by_name(name)
        writer.write(topic, row.type, row.durability, log_time, serialize(message))
    writer.close()


@pytest.fixture
def small_record(tmp_path, typestore) -> Path:
    from std_msgs.msg import Float64

    path = tmp_path / "record"
    messages = []
    for k in range(50):
        messages.append(("/uav1/pose", "pose", 10**9 + k * 10**7, pose(100 + k, float(k))))
    for k in range(5):
        messages.append(("/uav1/state", "state", 10**9 + k * 10**8,
                         state(100 + k, "tracking" if k else "joining")))
        messages.append(("/uav1/max_variance", "max_variance", 10**9 + k, Float64(data=k / 2)))
    write_record(path, typestore, messages)
    return path


def test_every_mission_type_has_rosidls_type_hash(typestore):
    """The RIHS01 hash the record carries is the one rosidl generated for the installed type."""
    for topic in MISSION_TOPICS:
        package, _, name = topic.type.split("/")
        generated = json.loads((SHARE / package / "msg" / f"{name}.json").read_text())
        assert typestore.hash_rihs01(topic.type) == generated["type_hashes"][0]["hash_string"]


def test_a_record_reads_back_with_the_mcap_library_alone(small_record):
    files = sorted(small_record.glob("*.mcap"))
    assert [f.name for f in files] == ["record.mcap"]
    metadata = yaml.safe_load((small_record / "metadata.yaml").read_text())
    info = metadata["rosbag2_bagfile_information"]
    assert info["storage_identifier"] == "mcap" and info["version"] == 9
    listed = {t["topic_metadata"]["name"]: (t["topic_metadata"]["type"], t["message_count"])
              for t in info["topics_with_message_count"]}
    assert listed == {"/uav1/pose": ("geometry_msgs/msg/PoseStamped", 50),
                      "/uav1/state": ("ftop_msgs/msg/TrackerState", 5),
                      "/uav1/max_variance": ("std_msgs/msg/Float64", 5)}
    state_qos = next(t for t in info["topics_with_message_count"]
                     if t["topic_metadata"]["name"] == "/uav1/state")
    assert state_qos["topic_metadata"]["offered_qos_profiles"][0]["durability"] == \
        "transient_local"
    with files[0].open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        schemas = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
        counted = {c.topic: summary.statistics.channel_message_counts[i]
                   for i, c in summary.channels.items()}
        decoded: dict[str, list] = {}
        for schema, channel, _, message in reader.iter_decoded_messages():
            assert schema.encoding == "ros2msg"
            decoded.setdefault(channel.topic, []).append(message)
    assert {t: (s.name, counted[t]) for t, s in schemas.items()} == listed
    assert {t: len(m) for t, m in decoded.items()} == {t: n for t, (_, n) in listed.items()}
    assert [m.pose.position.x for m in decoded["/uav1/pose"]] == [float(k) for k in range(50)]
    last = decoded["/uav1/state"][-1]
    assert (last.phase_name, last.mode, list(last.refused_values)) == ("tracking", "GUIDED",
                                                                      [12.5])
    assert b"MSG: std_msgs/Header" in schemas["/uav1/state"].data
    assert record_topics(small_record)["/uav1/pose"].count == 50


def test_read_messages_decodes_by_the_embedded_definitions(small_record):
    got = read_messages(small_record, {"/uav1/state": "ftop_msgs/msg/TrackerState",
                                       "/uav1/estimates": "ftop_msgs/msg/PoiEstimateArray"})
    assert [m.phase_name for _, m in got["/uav1/state"]] == ["joining"] + ["tracking"] * 4
    assert got["/uav1/estimates"] == []
    with pytest.raises(RecordError, match="topic /uav1/pose has type geometry_msgs/msg/"
                                          "PoseStamped, expected nav_msgs/msg/Odometry"):
        read_messages(small_record, {"/uav1/pose": "nav_msgs/msg/Odometry"})


def test_a_topic_the_report_does_not_read_never_stops_it(small_record, tmp_path):
    """A topic rosbags hashes differently from rosidl does not make the record unreadable.

    ros2 bag record -a also records topics of other types, std_msgs/msg/Char for one.
    """
    from rosbags.highlevel import AnyReader, AnyReaderError
    from std_msgs.msg import Char

    record = tmp_path / "ros2_bag_record"
    rewrite_as_ros2_bag_record(small_record, record, extra=[
        ("/chatter", "std_msgs/msg/Char", 10**9 + k, serialize(Char(data=65 + k)))
        for k in range(3)])
    with pytest.raises(AnyReaderError, match="std_msgs/msg/Char.* hash mismatch"):
        AnyReader([record]).open()  # why bag.py reads with rosbags' plain rosbag2 Reader
    got = read_messages(record, {"/uav1/state": "ftop_msgs/msg/TrackerState",
                                 "/chatter": "std_msgs/msg/Char"})
    assert [m.phase_name for _, m in got["/uav1/state"]] == ["joining"] + ["tracking"] * 4
    assert [m.data for _, m in got["/chatter"]] == [65, 66, 67]
    assert record_topics(record)["/chatter"] == RecordedTopicInfo("/chatter",
                                                                  "std_msgs/msg/Char", 3)


def test_a_record_is_never_overwritten(small_record, typestore):
    with pytest.raises(RecordError, match="exists already"):
        RecordWriter(small_record, typestore)


def test_the_report_names_the_topic_a_record_lacks(small_record, typestore, tmp_path):
    with pytest.raises(RecordError, match="no ftop_msgs/msg/Trajectory topic: not the record "
                                          "of an ftop mission"):
        mission_record(small_record)
    from ftop_msgs.msg import Trajectory

    path = tmp_path / "no_estimates"
    write_record(path, typestore, [
        ("/trajectory", "trajectory", 1, Trajectory(trajectory_id=1)),
        ("/state", "state", 2, state(1, "tracking")), ("/pose", "pose", 3, pose(1, 0.0))])
    with pytest.raises(RecordError, match=r"no messages on /estimates \(the variances against "
                                          r"the bounds\)"):
        mission_record(path)


def test_two_missions_need_a_namespace(tmp_path, typestore):
    from ftop_msgs.msg import Trajectory

    path = tmp_path / "fleet"
    write_record(path, typestore, [
        ("/uav1/trajectory", "trajectory", 1, Trajectory(trajectory_id=1)),
        ("/uav2/trajectory", "trajectory", 2, Trajectory(trajectory_id=1))])
    with pytest.raises(RecordError, match="several missions .*/uav1/, /uav2/"):
        mission_namespace(path)
    assert mission_namespace(path, "uav2") == "/uav2/"
    with pytest.raises(RecordError, match="no .* topic /uav3/trajectory"):
        mission_namespace(path, "/uav3")


def broken(record: Path, how: str) -> Path:
    mcap = record / "record.mcap"
    if how == "cut short":
        data = mcap.read_bytes()
        mcap.write_bytes(data[: len(data) // 2])
    elif how == "no metadata.yaml":
        (record / "metadata.yaml").unlink()
    elif how == "no storage":
        mcap.unlink()
    elif how == "overwritten":
        # the first chunk's CRC field (magic 8 + header record 35 + opcode 1, length 8, times
        # and size 24): rosbags writes 0 (none); another value must match the chunk's bytes.
        # (Payload bytes that still parse are not detected: the chunks carry no CRC.)
        data = bytearray(mcap.read_bytes())
        assert data[43] == 0x06  # a chunk record
        data[76:80] = b"\xff" * 4
        mcap.write_bytes(bytes(data))
    elif how == "not mcap":
        mcap.write_bytes(b"hello" * 100)
    return record


@pytest.mark.parametrize("how, expected", [
    ("cut short", r"record\.mcap: truncated: it ends \(\d+ bytes\) without MCAP's footer"),
    ("no metadata.yaml", r"no metadata\.yaml beside record\.mcap: the record was not closed"),
    ("no storage", r"metadata\.yaml lists the storage file record\.mcap, which is missing"),
    ("overwritten", r"corrupt storage after 0 of 60 messages: Chunk checksum mismatch"),
    ("not mcap", r"record\.mcap: not an MCAP file"),
])
def test_a_broken_record_says_what_is_missing(small_record, how, expected):
    record = broken(small_record, how)
    with pytest.raises(RecordError, match=expected):
        read_messages(record, {"/uav1/pose": "geometry_msgs/msg/PoseStamped",
                               "/uav1/state": "ftop_msgs/msg/TrackerState",
                               "/uav1/max_variance": "std_msgs/msg/Float64"})


def test_ftop_report_of_a_broken_record_is_one_error_line(small_record, tmp_path):
    record = broken(small_record, "cut short")
    ftop = Path(sys.executable).parent / "ftop"
    for path in (record, tmp_path / "nothing"):
        result = subprocess.run([str(ftop), "report", str(path)], capture_output=True,
                                text=True, timeout=60)
        assert result.returncode == 2, result
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"ftop report: error: {path}"), lines
        assert result.stdout == ""


def test_latched_topics_are_the_nodes_latched_publishers():
    """The recorder's QoS kinds match what the nodes offer (docs/interfaces.md is generated)."""
    text = (Path(__file__).resolve().parents[1] / "docs" / "interfaces.md").read_text()
    for topic in MISSION_TOPICS:
        rows = [line for line in text.splitlines()
                if line.startswith(f"| publishes | `{topic.name}` |")]
        for row in rows:
            assert ("transient local" in row) == (topic.durability == LATCHED), row


def test_ftop_reports_default_min_loops_is_the_missions():
    """The help's default is MissionCriteria's (kept out of register: no scipy at start-up)."""
    from ftop_core.cli.commands import build_parser
    from ftop_core.evaluation.mission import MissionCriteria

    parser = build_parser()
    action = next(a for a in parser._subparsers._group_actions[0].choices["report"]._actions
                  if a.dest == "min_loops")
    assert f"default: {MissionCriteria().min_loops}," in action.help
