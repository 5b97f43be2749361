"""rosbag2 (mcap, sqlite3) and ROS 1 bag reading, rosbag2 writing, through ``rosbags``.

Reading yields ``(topic, stamp_ns, message)`` where ``stamp_ns`` is the bag's record (log) time
and ``message`` a ``rosbags`` message (duck-type compatible with rclpy messages; PointCloud2
``data`` is a numpy uint8 array), or a :class:`RawMessage` with the CDR bytes when ``raw=True``.
Writing accepts raw CDR bytes + type name, rclpy messages and rosbags messages. Every failure
(missing file, truncated or corrupt bag, missing topic) raises :class:`BagError` naming the file.
"""
from __future__ import annotations

import functools
import importlib
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, NamedTuple, Optional, Sequence, Union

from msg_tools.errors import BagError

PathLike = Union[str, Path]
STORAGES = ("mcap", "sqlite3")


class RawMessage(NamedTuple):
    """A serialised message: CDR bytes (ROS 2) or ROS 1 bytes, and its type ('pkg/msg/Name')."""

    data: bytes
    msgtype: str


@dataclass(frozen=True)
class TopicInfo:
    name: str
    msgtype: str
    count: int


@dataclass(frozen=True)
class BagInfo:
    """Summary of a bag; record times in nanoseconds (``end_ns`` = last message)."""

    path: Path
    storage: str
    topics: dict
    start_ns: int
    end_ns: int
    message_count: int

    @property
    def duration_ns(self) -> int:
        return max(0, self.end_ns - self.start_ns) if self.message_count else 0


@functools.lru_cache(maxsize=1)
def typestore() -> Any:
    """The rosbags type store for ROS 2 Jazzy (shared, immutable use)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _bag_path(path: PathLike) -> Path:
    p = Path(path)
    if p.name == "metadata.yaml":
        p = p.parent
    if not p.exists():
        raise BagError(f"bag not found: {p}")
    return p


def _fail(path: Path, err: Exception) -> BagError:
    return BagError(f"{path}: cannot read bag ({type(err).__name__}: {err})")


class _Reader:
    """Context manager around ``rosbags.highlevel.AnyReader`` translating its errors to BagError."""

    def __init__(self, path: PathLike) -> None:
        self.path = _bag_path(path)
        self.reader: Any = None

    def __enter__(self) -> Any:
        from rosbags.highlevel import AnyReader

        try:
            self.reader = AnyReader([self.path], default_typestore=typestore())
            self.reader.open()
        except Exception as err:  # rosbags raises many types for corrupt input (sqlite3, struct, yaml...)
            raise _fail(self.path, err) from err
        return self.reader

    def __exit__(self, *exc: Any) -> None:
        if self.reader is not None and self.reader.stack is not None:
            self.reader.close()


def _storage_name(reader: Any, path: Path) -> str:
    if not reader.is2:
        return "ros1"
    files = [path] if path.is_file() else sorted(path.iterdir())
    suffixes = {f.suffix for f in files}
    return "mcap" if ".mcap" in suffixes else "sqlite3" if ".db3" in suffixes else "unknown"


def bag_info(path: PathLike) -> BagInfo:
    """Topics (type, count), start/end record time and message count of a bag."""
    with _Reader(path) as reader:
        bag = Path(reader.paths[0])
        topics = {name: TopicInfo(name, info.msgtype or "?", int(info.msgcount))
                  for name, info in sorted(reader.topics.items())}
        count = int(reader.message_count)
        # rosbags' end_time is one past the last message
        start, end = (int(reader.start_time), int(reader.end_time) - 1) if count else (0, 0)
        return BagInfo(bag, _storage_name(reader, bag), topics, start, end, count)


def _select(reader: Any, path: Path, topics: Optional[Sequence[str]]) -> list:
    if topics is None:
        return list(reader.connections)
    existing = sorted({c.topic for c in reader.connections})
    missing = [t for t in topics if t not in existing]
    if missing:
        raise BagError(f"{path}: topic(s) {missing} not in bag; topics present: {existing}")
    return [c for c in reader.connections if c.topic in set(topics)]


def read_messages(path: PathLike, topics: Optional[Sequence[str]] = None, *, raw: bool = False,
                  start_ns: Optional[int] = None, stop_ns: Optional[int] = None
                  ) -> Iterator[tuple[str, int, Any]]:
    """Iterator of ``(topic, stamp_ns, message)`` in record-time order for ``topics`` (None: all).

    ``raw=True`` yields :class:`RawMessage` instead of deserialising. ``start_ns`` (inclusive) and
    ``stop_ns`` (exclusive) bound the record time. The bag is opened and the topics checked at call
    time: a missing bag or topic raises BagError (listing the topics present) before iterating; a
    corrupt or truncated part raises BagError when reached.
    """
    context = _Reader(path)
    reader = context.__enter__()
    try:
        connections = _select(reader, Path(reader.paths[0]), topics)
    except BagError:
        context.__exit__()
        raise
    return _iterate(context, reader, connections, raw, start_ns, stop_ns)


def _iterate(context: _Reader, reader: Any, connections: list, raw: bool,
             start_ns: Optional[int], stop_ns: Optional[int]) -> Iterator[tuple[str, int, Any]]:
    try:
        if not connections:
            return
        for conn, stamp, data in reader.messages(connections=connections, start=start_ns, stop=stop_ns):
            msg = RawMessage(bytes(data), conn.msgtype) if raw else reader.deserialize(data, conn.msgtype)
            yield conn.topic, int(stamp), msg
    except BagError:
        raise
    except Exception as err:
        raise _fail(context.path, err) from err
    finally:
        context.__exit__()


def msgtype_of(msg: Any) -> str:
    """'pkg/msg/Name' of an rclpy or rosbags message object."""
    name = getattr(msg, "__msgtype__", None)
    if isinstance(name, str):
        return name
    cls = type(msg)
    parts = cls.__module__.split(".")
    if hasattr(cls, "_TYPE_SUPPORT") or (len(parts) >= 2 and parts[1] in ("msg", "srv", "action")):
        return f"{parts[0]}/{parts[1]}/{cls.__name__}"
    raise BagError(f"cannot tell the ROS message type of a {cls.__module__}.{cls.__name__}")


def _is_rclpy(msg: Any) -> bool:
    return hasattr(type(msg), "_TYPE_SUPPORT") or hasattr(type(msg), "get_fields_and_field_types")


def serialize(msg: Any, msgtype: Optional[str] = None) -> RawMessage:
    """CDR bytes (padding zeroed) of an rclpy message, a rosbags message, a RawMessage or (bytes + ``msgtype``)."""
    if isinstance(msg, RawMessage):
        return msg
    if isinstance(msg, (bytes, bytearray, memoryview)):
        if not msgtype:
            raise BagError("raw bytes need a msgtype ('pkg/msg/Name')")
        return RawMessage(bytes(msg), msgtype)
    name = msgtype or msgtype_of(msg)
    try:
        if _is_rclpy(msg):
            from rclpy.serialization import serialize_message

            # rclpy leaves CDR alignment padding uninitialised; a rosbags round trip zeroes it, so the
            # same message always gives the same bytes (reproducible fixtures)
            msg = typestore().deserialize_cdr(serialize_message(msg), name)
        return RawMessage(bytes(typestore().serialize_cdr(msg, name)), name)
    except BagError:
        raise
    except Exception as err:
        raise BagError(f"cannot serialise {type(msg).__name__} as {name}: {err}") from err


def rclpy_class(msgtype: str) -> type:
    """The rclpy message class of 'pkg/msg/Name' (the package must be importable)."""
    parts = msgtype.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3:
        raise BagError(f"not a message type name: {msgtype!r}")
    try:
        return getattr(importlib.import_module(f"{parts[0]}.{parts[1]}"), parts[2])
    except (ImportError, AttributeError) as err:
        raise BagError(f"rclpy message type {msgtype} is not available: {err}") from err


def to_rclpy(msg: Any, msgtype: Optional[str] = None) -> Any:
    """Convert a deserialised rosbags message (or RawMessage / CDR bytes) to the rclpy message, via CDR."""
    from rclpy.serialization import deserialize_message

    raw = serialize(msg, msgtype)
    return deserialize_message(raw.data, rclpy_class(raw.msgtype))


def from_rclpy(msg: Any) -> Any:
    """Convert an rclpy message to the rosbags (Jazzy type store) message, via CDR."""
    raw = serialize(msg)
    return typestore().deserialize_cdr(raw.data, raw.msgtype)


def _header_stamp_ns(msg: Any) -> Optional[int]:
    stamp = getattr(getattr(msg, "header", None), "stamp", None)
    if stamp is None or not hasattr(stamp, "sec"):
        return None
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


class BagWriter:
    """Write a rosbag2 bag (directory with metadata.yaml), ``storage`` 'mcap' (default) or 'sqlite3'.

    >>> with BagWriter("out_bag") as bag:
    ...     bag.write("/points", cloud)          # stamp from header.stamp
    ...     bag.write("/tf", tf_msg, stamp_ns=t)  # messages without header need stamp_ns

    ``overwrite=True`` replaces an existing bag directory (only one holding a metadata.yaml).
    """

    def __init__(self, path: PathLike, storage: str = "mcap", *, overwrite: bool = False) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer

        if storage not in STORAGES:
            raise BagError(f"unknown storage {storage!r}; choose one of {STORAGES}")
        self.path = Path(path)
        if self.path.exists():
            if not overwrite:
                raise BagError(f"{self.path} exists already (pass overwrite=True to replace it)")
            if not (self.path / "metadata.yaml").is_file():
                raise BagError(f"{self.path} exists and is not a rosbag2 directory; not overwriting")
            shutil.rmtree(self.path)
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        self._writer = Writer(self.path, version=Writer.VERSION_LATEST, storage_plugin=plugin)
        self._connections: dict[tuple[str, str], Any] = {}
        self._open = False

    def __enter__(self) -> "BagWriter":
        self.open()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def open(self) -> None:
        if not self._open:
            self._writer.open()
            self._open = True

    def close(self) -> None:
        if self._open:
            self._writer.close()
            self._open = False

    def _connection(self, topic: str, msgtype: str) -> Any:
        key = (topic, msgtype)
        if key not in self._connections:
            if any(t == topic for t, _ in self._connections):
                raise BagError(f"topic {topic} already has another type in {self.path}")
            try:
                self._connections[key] = self._writer.add_connection(topic, msgtype, typestore=typestore())
            except Exception as err:
                raise BagError(f"{self.path}: cannot add topic {topic} of type {msgtype}: {err}") from err
        return self._connections[key]

    def write(self, topic: str, msg: Any, stamp_ns: Optional[int] = None,
              msgtype: Optional[str] = None) -> None:
        """Append ``msg`` on ``topic`` at record time ``stamp_ns`` (default: the message's header stamp)."""
        if not self._open:
            raise BagError(f"{self.path}: writer is not open")
        if stamp_ns is None:
            stamp_ns = _header_stamp_ns(msg)
            if stamp_ns is None:
                raise BagError(f"message on {topic} has no header stamp; pass stamp_ns")
        raw = serialize(msg, msgtype)
        self._writer.write(self._connection(topic, raw.msgtype), int(stamp_ns), raw.data)
