"""A record rewritten in the layout ``ros2 bag record -s mcap`` (rosbag2 Jazzy) writes.

No ``ros2 bag`` exists on the pip route, so the tests build what it writes with Foxglove's
``mcap`` library (not rosbags, which wrote the source): the messages as they are, zstd chunks,
one ``ros2msg`` schema per type holding the raw ``.msg`` texts (comments and all) joined by
rosbag2's delimiter (80 ``=`` and ``MSG: pkg/msg/Name``, rosbag2's
docs/message_definition_encoding.md), and ``type_description_hash`` taken from rosidl's
generated ``.json`` (what rosbag2 records from the type support, in metadata.yaml and as each
channel's ``topic_type_hash``), not recomputed. Extra topics
(``extra``) stand for what ``ros2 bag record -a`` also catches.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from pathlib import Path

import yaml
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

SHARE = Path(sys.prefix) / "share"


def _msg_file(type_name: str) -> Path:
    package, _, name = type_name.split("/")
    return SHARE / package / "msg" / f"{name}.msg"


def rosidl_type_hash(type_name: str) -> str:
    """The RIHS01 hash rosidl generated for an installed type."""
    package, _, name = type_name.split("/")
    generated = json.loads((SHARE / package / "msg" / f"{name}.json").read_text())
    return generated["type_hashes"][0]["hash_string"]


def message_definition(type_name: str) -> str:
    """What rosbag2 embeds for a type: its .msg text, then every dependency's, delimited."""
    done: list[str] = []

    def visit(name: str) -> None:
        if name in done:
            return
        done.append(name)
        package = name.split("/")[0]
        for line in _msg_file(name).read_text().splitlines():
            words = line.split("#")[0].split()
            if len(words) < 2 or "=" in line.split("#")[0]:
                continue
            field_type = words[0].split("[")[0].split("<")[0]
            if "/" in field_type:
                visit(f"{field_type.split('/')[0]}/msg/{field_type.split('/')[-1]}")
            elif field_type[:1].isupper():  # a type of the same package
                visit(f"{package}/msg/{field_type}")

    visit(type_name)
    parts = []
    for number, name in enumerate(done):
        text = _msg_file(name).read_text()
        parts.append(text if number == 0 else "=" * 80 + f"\nMSG: {name}\n" + text)
    return "\n".join(parts)


def rewrite_as_ros2_bag_record(
    source: Path, target: Path, extra: Sequence[tuple[str, str, int, bytes]] = ()
) -> None:
    """Record ``source`` rewritten as ros2 bag record writes it, into a new directory ``target``.

    ``extra``: more messages (topic, type, log time ns, CDR bytes) on topics of their own.
    """
    target.mkdir()
    info = yaml.safe_load((source / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    (name,) = info["relative_file_paths"]
    out = target / f"{target.name}_0.mcap"
    topics = info["topics_with_message_count"]
    first_topic_qos = topics[0]["topic_metadata"]["offered_qos_profiles"]
    for entry in topics:
        entry["topic_metadata"]["type_description_hash"] = rosidl_type_hash(
            entry["topic_metadata"]["type"])
    with (source / name).open("rb") as stream, out.open("wb") as sink:
        reader = make_reader(stream)
        summary = reader.get_summary()
        writer = Writer(sink, compression=CompressionType.ZSTD, chunk_size=256 * 1024)
        writer.start(profile="ros2", library="rosbag2 layout (test)")
        schema_ids: dict[str, int] = {}

        def schema(type_name: str) -> int:
            if type_name not in schema_ids:
                schema_ids[type_name] = writer.register_schema(
                    type_name, "ros2msg", message_definition(type_name).encode())
            return schema_ids[type_name]

        channel_ids = {}
        for cid, channel in sorted(summary.channels.items()):
            type_name = summary.schemas[channel.schema_id].name
            channel_ids[cid] = writer.register_channel(
                channel.topic, "cdr", schema(type_name),
                {**channel.metadata, "topic_type_hash": rosidl_type_hash(type_name)})
        for _, channel, message in reader.iter_messages(log_time_order=True):
            writer.add_message(channel_ids[channel.id], message.log_time, message.data,
                               message.publish_time)
        extra_channels: dict[str, int] = {}
        for topic, type_name, log_time, data in extra:
            if topic not in extra_channels:
                extra_channels[topic] = writer.register_channel(topic, "cdr", schema(type_name), {
                    "offered_qos_profiles": yaml.safe_dump(first_topic_qos),
                    "topic_type_hash": rosidl_type_hash(type_name)})
                topics.append({"topic_metadata": {
                    "name": topic, "type": type_name, "serialization_format": "cdr",
                    "offered_qos_profiles": first_topic_qos, "type_description_hash":
                    rosidl_type_hash(type_name)}, "message_count": 0})
            writer.add_message(extra_channels[topic], log_time, data, log_time)
            next(t for t in topics if t["topic_metadata"]["name"] == topic)["message_count"] += 1
            info["message_count"] += 1
        writer.finish()
    info.update(relative_file_paths=[out.name], ros_distro="jazzy")
    info["files"] = [{"path": out.name, "starting_time": info["starting_time"],
                      "duration": info["duration"], "message_count": info["message_count"]}]
    (target / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}))
