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
    for name in _listed_files(path):
        file = path / name
        if not file.is_file():
            raise RecordError(f"{path}: metadata.yaml lists the storage file {name}, which is "
                              "missing")
        if file.suffix == ".mcap":
            _check_mcap_ends(file)


def _listed_files(path: Path) -> list[str]:
    """The storage files metadata.yaml lists (rosbag2's relative_file_paths)."""
    import yaml

    try:
        data = yaml.safe_load((path / "metadata.yaml").read_text(encoding="utf-8"))
        listed = data["rosbag2_bagfile_information"]["relative_file_paths"]
    except (OSError, UnicodeDecodeError, yaml.YAMLError, TypeError, KeyError) as error:
        raise RecordError(f"{path}/metadata.yaml: not rosbag2 metadata "
                          f"(rosbag2_bagfile_information.relative_file_paths): {error}") from None
    if not isinstance(listed, list) or not all(isinstance(n, str) for n in listed):
        raise RecordError(f"{path}/metadata.yaml: relative_file_paths is not a list of names")
    return listed


_MCAP_MAGIC = b"\x89MCAP0\r\n"


def _check_mcap_ends(file: Path) -> None:
    """An MCAP file starts and ends with its magic; one cut short lacks the closing one."""
    size = file.stat().st_size
    with file.open("rb") as stream:
        head = stream.read(len(_MCAP_MAGIC))
        stream.seek(max(0, size - len(_MCAP_MAGIC)))
        tail = stream.read()
    if head != _MCAP_MAGIC:
        raise RecordError(f"{file}: not an MCAP file (it does not begin with MCAP's magic)")
    if size < 2 * len(_MCAP_MAGIC) or tail != _MCAP_MAGIC:
        raise RecordError(f"{file}: truncated: it ends ({size} bytes) without MCAP's footer and "
                          "closing magic (the recorder did not finish writing it)")


def _reader(path: Path) -> Any:
    """An open rosbags rosbag2 Reader of ``path``; RecordError naming what fails.

    rosbags' low-level reader, not its AnyReader: AnyReader parses the definition of every
    topic and checks each against the record's type hash, so one topic the report never reads
    (a ``ros2 bag record -a`` of std_msgs/msg/Char, whose RIHS01 hash rosbags computes
    differently from rosidl) would make the whole record unreadable.
    """
    from rosbags.rosbag2 import Reader, ReaderError

    _check_layout(path)
    try:
        reader = Reader(path)
        reader.open()
    except ReaderError as error:
        raise RecordError(f"{path}: cannot be read (truncated or corrupt?): {error}") from None
    except (OSError, ValueError, KeyError, IndexError, TypeError, AssertionError) as error:
        raise RecordError(f"{path}: cannot be read (truncated or corrupt?): "
                          f"{type(error).__name__}: {error}") from None
    return reader


def _typestore(path: Path, connections: Iterable[Any]) -> Any:
    """A rosbags typestore of the types of ``connections``, from their embedded definitions.

    A topic recorded without a definition (a rosbag2 that could not find it) falls back to the
    standard ROS 2 Jazzy types rosbags ships; a custom type without one is a RecordError.
    """
    from rosbags.interfaces import MessageDefinitionFormat
    from rosbags.typesys import (
        Stores,
        TypesysError,
        get_types_from_idl,
        get_types_from_msg,
        get_typestore,
    )

    store = get_typestore(Stores.EMPTY)
    jazzy = None
    for connection in connections:
        definition = connection.msgdef
        try:
            if definition.format == MessageDefinitionFormat.MSG:
                types = get_types_from_msg(definition.data, connection.msgtype)
            elif definition.format == MessageDefinitionFormat.IDL:
                separator = "=" * 80 + "\n"
                parts = ([part.split("\n", 1)[1] for part in definition.data.split(separator)[1:]]
                         if definition.data.startswith(separator + "IDL: ")
                         else [definition.data])
                types = {}
                for idl in parts:
                    types.update(get_types_from_idl(idl))
            else:
                jazzy = jazzy or get_typestore(Stores.ROS2_JAZZY)
                if connection.msgtype not in jazzy.fielddefs:
                    raise RecordError(
                        f"{path}: topic {connection.topic} was recorded without the definition "
                        f"of {connection.msgtype} (and it is not a standard ROS 2 type)")
                types = {connection.msgtype: jazzy.fielddefs[connection.msgtype]}
                types.update(_dependencies(jazzy, connection.msgtype))
            store.register(types)
        except (TypesysError, ValueError, IndexError, KeyError) as error:
            raise RecordError(f"{path}: topic {connection.topic}: the record's definition of "
                              f"{connection.msgtype} does not parse: {error}") from None
    return store


def _dependencies(store: Any, msgtype: str) -> dict[str, Any]:
    """Every type a type of ``store`` uses, recursively (for a typestore of its own)."""
    from rosbags.interfaces import Nodetype

    out: dict[str, Any] = {}
    pending = [msgtype]
    while pending:
        _, fields = store.fielddefs[pending.pop()]
        for _, (kind, detail) in fields:
            name = None
            if kind == Nodetype.NAME:
                name = detail
            elif kind in (Nodetype.ARRAY, Nodetype.SEQUENCE) and detail[0][0] == Nodetype.NAME:
                name = detail[0][1]
            if name is not None and name not in out:
                out[name] = store.fielddefs[name]
                pending.append(name)
    return out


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
        typestore = _typestore(path, connections)
        counts = {name: 0 for name in wanted}
        try:
            for connection, log_time, raw in _messages(reader, connections):
                try:
                    message = typestore.deserialize_cdr(raw, connection.msgtype)
                except (SerdeError, ValueError, IndexError, KeyError, TypeError) as error:
                    raise RecordError(
                        f"{path}: topic {connection.topic}: message {counts[connection.topic] + 1}"
                        f" does not decode as {connection.msgtype} with the record's own "
                        f"definition: {error}") from None
                counts[connection.topic] += 1
                out[connection.topic].append((int(log_time), message))
        except RecordError:
            raise
        except Exception as error:  # noqa: BLE001 - any failure of untrusted bytes: say where
            kind = "" if isinstance(error, ReaderError) else f"{type(error).__name__}: "
            raise RecordError(
                f"{path}: corrupt storage after {sum(counts.values())} of "
                f"{sum(c.msgcount for c in connections)} messages: {kind}{error}") from None
        listed: dict[str, int] = {}
        for connection in connections:
            listed[connection.topic] = listed.get(connection.topic, 0) + connection.msgcount
        for topic, count in listed.items():
            if counts[topic] < count:
                raise RecordError(f"{path}: topic {topic}: the index lists {count} messages, "
                                  f"the storage holds {counts[topic]} (truncated?)")
        for messages in out.values():  # split records: one file after another
            messages.sort(key=lambda item: item[0])
        return out
    finally:
        reader.close()


def _messages(reader: Any, connections: Iterable[Any]) -> Iterable[tuple[Any, int, bytes]]:
    connections = list(connections)
    if not connections:
        return iter(())
    return reader.messages(connections=connections)
