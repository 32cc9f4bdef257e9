"""Reading a rosbag2 record (MCAP or SQLite storage) by its embedded message definitions.

A record is the directory ``ros2 bag record`` (or ftop's recorder) writes: ``metadata.yaml``
and the storage files it lists. Messages are decoded with the definitions stored in the record
itself (MCAP schemas, rosbag2's ``ros2msg`` text), through the ``rosbags`` library, so a record
of ftop's custom messages reads without the ftop_msgs package, and records written by ros2 bag
read like ftop's own. Decoded messages are plain objects with the fields of the ROS message
(``message.header.stamp.sec``, ...).

Every failure is a :class:`RecordError` that names the record and what is missing or broken
(no metadata.yaml, a storage file missing, a truncated or corrupt file, a topic of another type,
a message its definition cannot decode).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["RecordError", "RecordedTopicInfo", "read_messages", "record_topics"]


class RecordError(Exception):
    """A record that cannot be read, or lacks what is asked of it (the message says which)."""


@dataclass(frozen=True)
class RecordedTopicInfo:
    """One topic of a record: its full name, message type and number of messages."""

    name: str
    type: str
    count: int


def _check_layout(path: Path) -> None:
    if not path.exists():
        raise RecordError(f"{path}: no such record (a rosbag2 directory with metadata.yaml)")
    if path.is_file():
        raise RecordError(f"{path}: is a file; give the record's directory (the one that holds "
                          "metadata.yaml and the .mcap file)")
    if not (path / "metadata.yaml").is_file():
        storage = sorted(p.name for p in path.glob("*.mcap")) + sorted(
            p.name for p in path.glob("*.db3"))
        if storage:
            raise RecordError(
                f"{path}: no metadata.yaml beside {', '.join(storage)}: the record was not "
                "closed (its recorder was killed before it finished?); `ros2 bag reindex "
                f"{path}` rebuilds metadata.yaml from what the storage holds")
        raise RecordError(f"{path}: not a rosbag2 record: no metadata.yaml and no .mcap/.db3 "
                          "file in it")


def _reader(path: Path) -> Any:
    """An open rosbags AnyReader of ``path``; RecordError naming what fails."""
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.rosbag2 import ReaderError

    _check_layout(path)
    reader = AnyReader([path])
    try:
        reader.open()
    except (AnyReaderError, ReaderError) as error:
        raise RecordError(f"{path}: cannot be read (truncated or corrupt?): {error}") from None
    except (OSError, ValueError, KeyError, IndexError) as error:
        raise RecordError(f"{path}: cannot be read (truncated or corrupt?): "
                          f"{type(error).__name__}: {error}") from None
    return reader


def record_topics(path: str | Path) -> dict[str, RecordedTopicInfo]:
    """Topic name -> its type and message count, as the record's index says."""
    path = Path(path)
    reader = _reader(path)
    try:
        counts: dict[str, int] = {}
        types: dict[str, str] = {}
        for connection in reader.connections:
            counts[connection.topic] = counts.get(connection.topic, 0) + connection.msgcount
            if types.setdefault(connection.topic, connection.msgtype) != connection.msgtype:
                raise RecordError(f"{path}: topic {connection.topic} is recorded with two types, "
                                  f"{types[connection.topic]} and {connection.msgtype}")
        return {name: RecordedTopicInfo(name, types[name], counts[name]) for name in types}
    finally:
        reader.close()


def read_messages(
    path: str | Path, wanted: Mapping[str, str]
) -> dict[str, list[tuple[int, Any]]]:
    """Every message of the ``wanted`` topics (full name -> expected type), in log-time order.

    Returns topic -> [(log time ns, decoded message)]; a wanted topic absent from the record
    maps to an empty list (the caller decides whether that is an error). A topic recorded
    with another type than expected, a message that does not decode, or storage that ends
    early raise :class:`RecordError`.
    """
    from rosbags.rosbag2 import ReaderError
    from rosbags.serde import SerdeError

    path = Path(path)
    reader = _reader(path)
    out: dict[str, list[tuple[int, Any]]] = {name: [] for name in wanted}
    try:
        connections = []
        for connection in reader.connections:
            expected = wanted.get(connection.topic)
            if expected is None:
                continue
            if connection.msgtype != expected:
                raise RecordError(f"{path}: topic {connection.topic} has type "
                                  f"{connection.msgtype}, expected {expected}")
            connections.append(connection)
        counts = {name: 0 for name in wanted}
        try:
            for connection, log_time, raw in _messages(reader, connections):
                try:
                    message = reader.deserialize(raw, connection.msgtype)
                except (SerdeError, ValueError, IndexError, KeyError, TypeError) as error:
                    raise RecordError(
                        f"{path}: topic {connection.topic}: message {counts[connection.topic] + 1}"
                        f" does not decode as {connection.msgtype} with the record's own "
                        f"definition: {error}") from None
                counts[connection.topic] += 1
                out[connection.topic].append((int(log_time), message))
        except ReaderError as error:
            raise RecordError(f"{path}: storage ends early or is corrupt: {error}") from None
        listed: dict[str, int] = {}
        for connection in connections:
            listed[connection.topic] = listed.get(connection.topic, 0) + connection.msgcount
        for topic, count in listed.items():
            if counts[topic] < count:
                raise RecordError(f"{path}: topic {topic}: the index lists {count} messages, "
                                  f"the storage holds {counts[topic]} (truncated?)")
        return out
    finally:
        reader.close()


def _messages(reader: Any, connections: Iterable[Any]) -> Iterable[tuple[Any, int, bytes]]:
    connections = list(connections)
    if not connections:
        return iter(())
    return reader.messages(connections=connections)
