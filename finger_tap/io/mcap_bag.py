"""rosbag2-compatible MCAP files on top of ``mcap`` and ``mcap-ros2-support``.

Writing (:class:`BagWriter`) produces what ``ros2 bag record -s mcap`` produces: profile
``ros2``, one ``ros2msg`` schema per type holding the complete concatenated message definition
read from the installed ``.msg`` files, ``cdr`` channels carrying the ``offered_qos_profiles``
(and ``topic_type_hash``) metadata, zstd-compressed chunks with message indexes, and on close the
``rosbag2`` metadata record with the serialized bag metadata. The output file is unbuffered at the
Python level, so every chunk the ``mcap`` writer completes is handed to the OS at once: a process
killed with SIGKILL loses only the chunk it was filling.

Reading (:func:`read_bag`) walks the records with ``mcap``'s sequential reader and stops cleanly at
a truncated tail, so it reads finished and killed recordings alike. :meth:`TopicMessages.columns`
turns a topic into numpy columns: the decoding is ``mcap_ros2``'s; when every message on the topic
has the same size (fixed layout, as for all finger_tap topics) the byte offset of each requested
field is located once and read for all messages at once, checked against a full decode of a sample.
"""

from __future__ import annotations

import os
import re
import struct
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from mcap.exceptions import EndOfFile
from mcap.opcode import Opcode
from mcap.records import Channel, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer
from mcap_ros2.decoder import DecoderFactory

from finger_tap.errors import InputError

#: Name of the metadata record rosbag2 reads (``serialized_metadata`` holds the bag metadata YAML).
ROSBAG2_METADATA = "rosbag2"
#: rosbag2 metadata version whose QoS policies are written as names ("reliable", "keep_last", ...).
ROSBAG2_METADATA_VERSION = 9
#: RMW_DURATION_INFINITE, ns.
INFINITE_NS = 9223372036854775807
#: Default chunk size, bytes (as ``ros2 bag record``'s MCAP plugin).
DEFAULT_CHUNK_SIZE = 1024 * 1024

_PRIMITIVES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
})
_DELIMITER = "=" * 80


# --------------------------------------------------------------------------- message definitions

def _share_directories() -> list[Path]:
    """Install prefixes' ``share`` dirs: AMENT_PREFIX_PATH (a ROS install), then this interpreter's."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    return [Path(p) / "share" for p in prefixes]


def _msg_file(type_name: str) -> tuple[str, Path]:
    """(package, path of the .msg file) for ``pkg/Type`` or ``pkg/msg/Type``."""
    parts = type_name.split("/")
    if len(parts) == 2:
        package, name = parts
    elif len(parts) == 3 and parts[1] == "msg":
        package, name = parts[0], parts[2]
    else:
        raise InputError(f"message type must be 'package/msg/Type', got {type_name!r}")
    for share in _share_directories():
        path = share / package / "msg" / f"{name}.msg"
        if path.is_file():
            return package, path
    raise InputError(f"no installed definition for message type {type_name!r} "
                     f"(looked in {', '.join(str(s) for s in _share_directories())})")


def _field_types(text: str, package: str) -> list[str]:
    """Sorted, package-qualified non-primitive field types of a .msg text."""
    found = set()
    for line in text.splitlines():
        tokens = line.split("#", 1)[0].split()
        if len(tokens) < 2:
            continue
        base = re.sub(r"(\[[^\]]*\]|<=\d+)+$", "", tokens[0])  # drop array and string bounds
        if base not in _PRIMITIVES:
            found.add(base if "/" in base else f"{package}/{base}")
    return sorted(found)


def message_definition(type_name: str) -> str:
    """Complete ``ros2msg`` definition of ``type_name`` (e.g. ``sensor_msgs/msg/JointState``).

    The type's own .msg text, then each dependency once, depth first in sorted order, after a line
    of 80 ``=`` and ``MSG: <type as referenced>``: the concatenation rosbag2 stores in MCAP schemas.
    """
    seen: set[str] = set()

    def expand(name: str) -> str:
        package, path = _msg_file(name)
        text = path.read_text()
        out = text
        for dep in _field_types(text, package):
            if dep not in seen:
                seen.add(dep)
                out += f"\n{_DELIMITER}\nMSG: {dep}\n" + expand(dep)
        return out

    return expand(type_name)


# --------------------------------------------------------------------------- QoS and metadata

@dataclass(frozen=True)
class QosOffer:
    """One publisher's offered QoS, in rosbag2's names; durations in ns."""

    history: str = "keep_last"  #: keep_last | keep_all | system_default | unknown
    depth: int = 10
    reliability: str = "reliable"  #: reliable | best_effort | system_default
    durability: str = "volatile"  #: volatile | transient_local | system_default
    deadline: int = INFINITE_NS
    lifespan: int = INFINITE_NS
    liveliness: str = "automatic"  #: automatic | manual_by_topic | system_default
    liveliness_lease_duration: int = INFINITE_NS
    avoid_ros_namespace_conventions: bool = False

    def as_yaml_node(self) -> dict[str, Any]:
        """The mapping rosbag2 serializes (durations as {sec, nsec})."""
        node: dict[str, Any] = {}
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if name in ("deadline", "lifespan", "liveliness_lease_duration"):
                sec, nsec = divmod(int(value), 1_000_000_000)
                value = {"sec": sec, "nsec": nsec}
            node[name] = value
        return node


def qos_profiles_yaml(offers: Sequence[QosOffer]) -> str:
    """The ``offered_qos_profiles`` string rosbag2 stores per topic (a YAML list, "" when empty)."""
    if not offers:
        return ""
    return yaml.safe_dump([o.as_yaml_node() for o in offers], sort_keys=False, default_flow_style=False)


def ros_distro() -> str:
    """$ROS_DISTRO, or the distribution the installed rclpy wheels belong to."""
    return os.environ.get("ROS_DISTRO", "kilted")


@dataclass
class _Topic:
    name: str
    type_name: str
    qos_yaml: str
    type_hash: str
    channel_id: int
    count: int = 0


class _UnbufferedSink:
    """A binary file whose every write goes straight to the OS.

    ``mcap.Writer`` writes whole records (a completed chunk at once) and wraps raw streams in a
    BufferedWriter; handing it this non-raw object keeps completed chunks out of Python buffers.
    """

    def __init__(self, path: Path) -> None:
        self._raw = open(path, "wb", buffering=0)

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        while view:
            view = view[self._raw.write(view):]
        return len(data)

    def tell(self) -> int:
        return self._raw.tell()

    def flush(self) -> None:
        """Nothing is buffered."""

    def close(self) -> None:
        self._raw.close()


class BagWriter:
    """Writes one rosbag2-compatible MCAP file (see the module docstring).

    ``chunk_size`` (bytes) bounds what is held in memory: the chunk being filled.
    Use as a context manager or call :meth:`close`, which writes the rosbag2 metadata record,
    the summary and the footer.
    """

    def __init__(self, path: str | os.PathLike, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 compression: str = "zstd") -> None:
        if chunk_size <= 0:
            raise InputError(f"chunk_size must be a positive number of bytes, got {chunk_size}")
        kinds = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
        if compression not in kinds:
            raise InputError(f"compression must be one of {', '.join(kinds)}, got {compression!r}")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = _UnbufferedSink(self.path)
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=kinds[compression])
        self._compression = "" if compression == "none" else compression
        self._writer.start(profile="ros2", library="finger_tap mcap_bag")
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self._start_ns: int | None = None
        self._end_ns = 0
        self._closed = False

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return sum(t.count for t in self._topics.values())

    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return {name: t.count for name, t in self._topics.items()}

    def add_topic(self, name: str, type_name: str, offers: Sequence[QosOffer] = (),
                  type_hash: str = "") -> None:
        """Register a topic (``type_name`` like ``sensor_msgs/msg/JointState``) before writing to it."""
        if name in self._topics:
            return
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            schema_id = self._writer.register_schema(
                type_name, SchemaEncoding.ROS2, message_definition(type_name).encode())
            self._schemas[type_name] = schema_id
        qos_yaml = qos_profiles_yaml(offers)
        channel_id = self._writer.register_channel(
            topic=name, message_encoding=MessageEncoding.CDR, schema_id=schema_id,
            metadata={"offered_qos_profiles": qos_yaml, "topic_type_hash": type_hash},
        )
        self._topics[name] = _Topic(name, type_name, qos_yaml, type_hash, channel_id)

    def write(self, topic: str, data: bytes, log_time: int, publish_time: int | None = None,
              sequence: int = 0) -> None:
        """Append one serialized (CDR) message; times in ns (log time = receive time)."""
        t = self._topics[topic]
        self._writer.add_message(channel_id=t.channel_id, log_time=log_time, data=data,
                                 publish_time=log_time if publish_time is None else publish_time,
                                 sequence=sequence)
        t.count += 1
        self._start_ns = log_time if self._start_ns is None else min(self._start_ns, log_time)
        self._end_ns = max(self._end_ns, log_time)

    def bag_metadata(self) -> dict[str, Any]:
        """rosbag2's BagMetadata (version 9) for what was written."""
        start = self._start_ns or 0
        duration = max(0, self._end_ns - start)
        return {
            "version": ROSBAG2_METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self.message_count,
            "topics_with_message_count": [
                {"topic_metadata": {"name": t.name, "type": t.type_name, "serialization_format": "cdr",
                                    "offered_qos_profiles": t.qos_yaml, "type_description_hash": t.type_hash},
                 "message_count": t.count}
                for t in self._topics.values()
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.path.name],
            "files": [{"path": self.path.name, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": self.message_count}],
            "custom_data": {},
            "ros_distro": ros_distro(),
        }

    def close(self) -> None:
        """Write the rosbag2 metadata record, the summary and the footer; idempotent."""
        if self._closed:
            return
        self._closed = True
        self._writer.add_metadata(ROSBAG2_METADATA, {
            "serialized_metadata": yaml.safe_dump(self.bag_metadata(), sort_keys=False),
        })
        self._writer.finish()
        self._file.close()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --------------------------------------------------------------------------- reading

_PATH_PART = re.compile(r"([A-Za-z_]\w*)(?:\[(\d+)\])?")


def _parts(path: str) -> list[tuple[str, int | None]]:
    parts = []
    for piece in path.split("."):
        m = _PATH_PART.fullmatch(piece)
        if m is None:
            raise InputError(f"field path must look like 'header.stamp.sec' or 'data[3]', got {path!r}")
        parts.append((m.group(1), None if m.group(2) is None else int(m.group(2))))
    return parts


def field_value(message: Any, path: str) -> Any:
    """The field of a decoded message at ``path`` (``header.stamp.sec``, ``position[0]``)."""
    value = message
    for name, index in _parts(path):
        value = getattr(value, name)
        if index is not None:
            value = value[index]
    return value


@dataclass
class TopicMessages:
    """The messages of one topic: serialized payloads with their log times (ns)."""

    name: str
    type_name: str
    definition: str  #: complete ros2msg definition
    metadata: dict[str, str] = field(default_factory=dict)  #: channel metadata
    log_times: list[int] = field(default_factory=list)
    payloads: list[bytes] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.payloads)

    def _decoder(self) -> Any:
        schema = Schema(id=0, name=self.type_name, encoding=SchemaEncoding.ROS2, data=self.definition.encode())
        return DecoderFactory().decoder_for(MessageEncoding.CDR, schema)

    def decoded(self) -> list[Any]:
        """All messages decoded by ``mcap_ros2``."""
        decode = self._decoder()
        return [decode(p) for p in self.payloads]

    def log_time_array(self) -> np.ndarray:
        """Log (receive) times, ns, int64."""
        return np.asarray(self.log_times, dtype=np.int64)

    def columns(self, paths: Iterable[str]) -> dict[str, np.ndarray]:
        """numpy column per field path (float fields float64, integer fields int64)."""
        paths = list(paths)
        if not self.payloads:
            return {p: np.empty(0) for p in paths}
        fast = self._fixed_layout_columns(paths)
        if fast is not None:
            return fast
        decoded = self.decoded()
        return {p: np.asarray([field_value(m, p) for m in decoded]) for p in paths}

    def _fixed_layout_columns(self, paths: list[str]) -> dict[str, np.ndarray] | None:
        """Columns read at fixed byte offsets, or None when the layout is not fixed or cannot be verified.

        The offset of each field is where the little-endian bytes of its value, decoded from the
        first message, sit in that message; of several such places, the one whose bytes equal the
        decoded value in 32 messages spread over the topic. Every column is then checked against a
        full decode of those 32 (a field always equal to another reads the same either way).
        """
        size = len(self.payloads[0])
        n = len(self.payloads)
        if n < 64 or any(len(p) != size for p in self.payloads) or self.payloads[0][1:2] != b"\x01":
            return None
        decode = self._decoder()
        probes = np.unique(np.linspace(0, n - 1, 32).astype(int))
        decoded = {int(k): decode(self.payloads[k]) for k in probes}
        table = np.frombuffer(b"".join(self.payloads), dtype=np.uint8).reshape(n, size)
        out = {}
        for path in paths:
            value = field_value(decoded[0], path)
            if isinstance(value, float):
                fmt = "<d"
            elif isinstance(value, int) and not isinstance(value, bool):
                fmt = "<i"
            else:
                return None
            width = struct.calcsize(fmt)
            pattern = b"(?=" + re.escape(struct.pack(fmt, value)) + b")"  # overlapping occurrences too
            candidates = [m.start() for m in re.finditer(pattern, self.payloads[0])]
            found = next((at for at in candidates if all(
                struct.unpack_from(fmt, self.payloads[k], at)[0] == field_value(decoded[k], path) for k in decoded)),
                None)
            if found is None:
                return None
            raw = np.ascontiguousarray(table[:, found:found + width]).view(fmt).ravel()
            out[path] = raw.astype(np.float64 if fmt == "<d" else np.int64)
        return out


@dataclass
class Bag:
    """A recording read back: per-topic messages, metadata records, and whether it was finished."""

    path: Path
    profile: str
    topics: dict[str, TopicMessages]
    metadata: dict[str, dict[str, str]]
    complete: bool  #: False when the file ends early (writer killed): completed chunks only

    def rosbag2_metadata(self) -> dict[str, Any] | None:
        """The parsed rosbag2 bag metadata, if the recording was closed properly."""
        record = self.metadata.get(ROSBAG2_METADATA)
        return None if record is None else yaml.safe_load(record["serialized_metadata"])

    def counts(self) -> dict[str, int]:
        """Messages per topic."""
        return {name: len(t) for name, t in self.topics.items()}


class _RecordReader(StreamReader):
    """``mcap``'s sequential reader, skipping the message-index records.

    A sequential read does not need them, and parsing them costs a fifth of the read time.
    """

    def _read_record(self, opcode: int, length: int) -> Any:
        if opcode == Opcode.MESSAGE_INDEX:
            return None  # StreamReader.records skips the unread body as padding
        return super()._read_record(opcode, length)


def read_bag(path: str | os.PathLike, topics: Iterable[str] | None = None) -> Bag:
    """Read an MCAP recording sequentially, tolerating a missing summary/footer (killed writer).

    Only messages of ``topics`` (all when None) are kept. Everything up to the last complete
    record is returned; ``Bag.complete`` says whether the footer was reached.
    """
    path = Path(path)
    wanted = None if topics is None else set(topics)
    schemas: dict[int, Schema] = {}
    sinks: dict[int, tuple[Any, Any] | None] = {}  # channel id -> (log_times.append, payloads.append)
    out: dict[str, TopicMessages] = {}
    metadata: dict[str, dict[str, str]] = {}
    profile = ""
    complete = False
    with open(path, "rb") as f:
        try:
            for record in _RecordReader(f).records:
                if type(record) is Message:
                    sink = sinks.get(record.channel_id)
                    if sink is not None:
                        sink[0](record.log_time)
                        sink[1](record.data)
                elif isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    topic = _channel_topic(record, schemas, out, wanted)
                    sinks[record.id] = None if topic is None else (topic.log_times.append, topic.payloads.append)
                elif isinstance(record, Metadata):
                    metadata[record.name] = dict(record.metadata)
                elif isinstance(record, Header):
                    profile = record.profile
            complete = True
        except EndOfFile:
            complete = False
    return Bag(path, profile, out, metadata, complete)


def _channel_topic(channel: Channel, schemas: Mapping[int, Schema], out: dict[str, TopicMessages],
                   wanted: set[str] | None) -> TopicMessages | None:
    if wanted is not None and channel.topic not in wanted:
        return None
    if channel.topic in out:
        return out[channel.topic]
    schema = schemas.get(channel.schema_id)
    if schema is None or schema.encoding != SchemaEncoding.ROS2 or channel.message_encoding != MessageEncoding.CDR:
        return None
    topic = TopicMessages(channel.topic, schema.name, schema.data.decode(), dict(channel.metadata))
    out[channel.topic] = topic
    return topic
