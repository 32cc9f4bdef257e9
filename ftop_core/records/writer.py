"""Writing a flight record: a rosbag2 directory with MCAP storage, definitions embedded.

What ``ros2 bag record -s mcap`` writes, through the ``rosbags`` library (its rosbag2 writer:
``metadata.yaml`` version 9 and ``<name>.mcap`` with one ``ros2msg`` schema per message type,
the full definition text with its dependencies, the RIHS01 type hash, and each topic's
offered QoS in the form ros2 bag play reads): ``ros2 bag info`` / ``ros2 bag play`` and
Foxglove open it, and the custom ftop_msgs decode from the record itself.

Messages arrive already serialised (CDR, as a raw ROS subscription delivers them) and are
stored as they are. The definitions of types that rosbags does not ship (ftop_msgs) come from
the installed ``.msg`` files, as rosbag2 takes them. Plain Python, no ROS import.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from .bag import RecordError
from .topics import LATCHED, STREAM

__all__ = ["RecordWriter", "mission_typestore", "offered_qos"]


def offered_qos(durability: str) -> Any:
    """The QoS profile an ftop node offers on a topic of this kind (rosbags' Qos)."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    if durability not in (LATCHED, STREAM):
        raise ValueError(f"durability must be {LATCHED!r} or {STREAM!r}, got {durability!r}")
    unspecified = QosTime(sec=0, nsec=0)  # rmw's default: no deadline, lifespan, lease
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=1 if durability == LATCHED else 10,
        reliability=QosReliability.RELIABLE,
        durability=QosDurability.TRANSIENT_LOCAL if durability == LATCHED else
        QosDurability.VOLATILE,
        deadline=unspecified, lifespan=unspecified, liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=unspecified, avoid_ros_namespace_conventions=False,
    )


def mission_typestore(types: Iterable[str], share_dir: Callable[[str], Path | None]) -> Any:
    """A rosbags typestore (ROS 2 Jazzy) that knows every type of ``types``.

    Packages that rosbags does not ship are read from their installed message files:
    ``share_dir(package) / "msg" / "*.msg"`` (``share_dir`` returns None for an unknown
    package). RecordError names a type that cannot be found.
    """
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    missing = sorted({t.split("/")[0] for t in types if t not in store.fielddefs})
    for package in missing:
        share = share_dir(package)
        files = sorted((share / "msg").glob("*.msg")) if share is not None else []
        if not files:
            raise RecordError(f"message package {package}: no installed .msg files "
                              f"({share}/msg)" if share else
                              f"message package {package}: not installed (no share directory)")
        definitions: dict[str, Any] = {}
        for file in files:
            definitions.update(get_types_from_msg(file.read_text(encoding="utf-8"),
                                                  f"{package}/msg/{file.stem}"))
        store.register(definitions)
    unknown = [t for t in types if t not in store.fielddefs]
    if unknown:
        raise RecordError(f"no message definition of {', '.join(unknown)}")
    return store


class RecordWriter:
    """An open record; :meth:`write` serialised messages, then :meth:`close` (see module).

    Args:
        path: the record's directory (created; it must not exist).
        typestore: definitions of every type to be written (:func:`mission_typestore`).
    """

    def __init__(self, path: str | Path, typestore: Any) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

        self.path = Path(path)
        self._typestore = typestore
        try:
            self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
            self._writer.open()
        except (WriterError, OSError) as error:
            raise RecordError(f"{self.path}: cannot create the record: {error}") from None
        self._connections: dict[tuple[str, str], Any] = {}
        self.counts: dict[str, int] = {}

    def write(self, topic: str, msgtype: str, durability: str, log_time_ns: int,
              serialized: bytes) -> None:
        """Store one CDR-serialised message of ``topic`` received at ``log_time_ns``.

        A topic's connection (schema, channel, offered QoS) is added with its first message,
        so the record lists the topics that carried messages, as ros2 bag record does.
        """
        key = (topic, msgtype)
        connection = self._connections.get(key)
        if connection is None:
            connection = self._writer.add_connection(
                topic, msgtype, typestore=self._typestore,
                offered_qos_profiles=[offered_qos(durability)])
            self._connections[key] = connection
        self._writer.write(connection, int(log_time_ns), bytes(serialized))
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def close(self) -> None:
        """Write the index, the summary and metadata.yaml."""
        self._writer.close()
