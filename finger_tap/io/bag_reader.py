"""Reading a recording (bag directory or .mcap) for what is intact in it, saying what was skipped.

:func:`read_bag` walks the MCAP records from the start, as a sequential reader does, and trusts
nothing it has not checked:

- the file must start with the MCAP magic (else :class:`~finger_tap.errors.InputError`: not a
  recording);
- each chunk is decompressed and its uncompressed CRC32 checked; a chunk that fails (CRC
  mismatch, bad compression, wrong size, a record running past its end) is skipped whole and named
  in :attr:`Bag.problems`, with the messages its message indexes say it held;
- a record whose length runs past the end of the file is the end of a cut file (a killed writer,
  a file missing its last bytes); an implausible record (unknown opcode with a length past the
  end) means damage: the reader looks for the next chunk whose CRC checks and goes on from there;
- the summary is used only if its CRC checks: its channels stand in for definitions lost with a
  damaged record, its statistics tell how many messages of each topic the file lost;
- each message must decode as its type (``mcap_ros2``) and give the fields a view asks for
  (:meth:`TopicMessages.columns`); one that does not is dropped and counted per topic.

:meth:`TopicMessages.columns` turns a topic into numpy columns: when the messages have the same size
(fixed layout, as every finger_tap topic) the byte offset of each requested field is located once and
read for all messages at once, checked against a full decode of a sample; messages of any other size
are decoded one by one.
"""

from __future__ import annotations

import io
import mmap
import os
import re
import struct
import zlib
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from mcap import stream_reader as mcap_stream
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Schema, Statistics
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap_ros2.decoder import DecoderFactory

from finger_tap.errors import InputError
from finger_tap.io.bag_directory import BagLayout, read_metadata_yaml
from finger_tap.io.bag_metadata import ROSBAG2_METADATA, missing_of

MAGIC = b"\x89MCAP0\r\n"
_RECORD = struct.Struct("<BQ")
_MESSAGE = struct.Struct("<HIQQ")  # channel, sequence, log time, publish time
_CHUNK = struct.Struct("<QQQI")  # start, end, uncompressed size, uncompressed crc
_KNOWN = frozenset(int(op) for op in Opcode)
#: Messages decoded one by one to check a fixed layout (spread over the topic).
PROBES = 32


class NotARecordingError(InputError):
    """The file is not an MCAP recording at all."""


class _EndOfDataError(Exception):
    """The end of the data section (DataEnd or Footer)."""


# --------------------------------------------------------------------------- decoded fields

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
    """The messages of one topic: serialized payloads with their log times (ns) and sequence numbers."""

    name: str
    type_name: str
    definition: str  #: complete ros2msg definition
    metadata: dict[str, str] = field(default_factory=dict)  #: channel metadata
    log_times: list[int] = field(default_factory=list)
    payloads: list[bytes] = field(default_factory=list)
    sequences: list[int] = field(default_factory=list)  #: the MCAP sequence field (the recorder: DDS publication)
    rejected: Counter[str] = field(default_factory=Counter)  #: reason -> messages dropped by :meth:`columns`

    def __len__(self) -> int:
        return len(self.payloads)

    def _decoder(self) -> Any:
        schema = Schema(id=0, name=self.type_name, encoding=SchemaEncoding.ROS2, data=self.definition.encode())
        return DecoderFactory().decoder_for(MessageEncoding.CDR, schema)

    def decoded(self) -> list[Any]:
        """All messages decoded by ``mcap_ros2`` (raises on one that does not decode)."""
        decode = self._decoder()
        return [decode(p) for p in self.payloads]

    def log_time_array(self) -> np.ndarray:
        """Log (receive) times, ns, int64."""
        return np.asarray(self.log_times, dtype=np.int64)

    def columns(self, paths: Iterable[str]) -> dict[str, np.ndarray]:
        """numpy column per field path (float fields float64, integer fields int64), plus ``log_time`` (ns).

        A message that does not decode, or lacks one of the fields, is left out of every column
        (counted in :attr:`rejected`), so the columns stay aligned.
        """
        paths = list(paths)
        n = len(self.payloads)
        if not n:
            return {"log_time": np.empty(0, np.int64), **{p: np.empty(0) for p in paths}}
        sizes = Counter(len(p) for p in self.payloads)
        size, _ = sizes.most_common(1)[0]
        same = np.fromiter((len(p) == size for p in self.payloads), bool, n)
        rows = np.flatnonzero(same)
        fast = self._fixed_layout_columns(paths, rows, size)
        keep = np.zeros(n, bool)
        values: dict[str, np.ndarray] = {p: np.zeros(n) for p in paths}
        if fast is not None:
            keep[rows] = True
            for p in paths:
                values[p] = values[p].astype(fast[p].dtype)
                values[p][rows] = fast[p]
            slow = np.flatnonzero(~same)
        else:
            slow = np.arange(n)
        if slow.size:
            decode = self._decoder()
            for k in slow.tolist():
                try:
                    message = decode(self.payloads[k])
                    row = [field_value(message, p) for p in paths]
                except Exception as exc:
                    reason = f"{len(self.payloads[k])}-byte message that does not decode as {self.type_name}" \
                        if not isinstance(exc, (AttributeError, IndexError)) else f"message without {paths}"
                    self.rejected[reason] += 1
                    continue
                keep[k] = True
                for p, v in zip(paths, row, strict=True):
                    if isinstance(v, float) and values[p].dtype != np.float64:
                        values[p] = values[p].astype(np.float64)
                    values[p][k] = v
        out = {p: np.asarray(v[keep]) for p, v in values.items()}
        out["log_time"] = self.log_time_array()[keep]
        for p in paths:
            if out[p].dtype.kind in "biu":
                out[p] = out[p].astype(np.int64)
        return out

    def _fixed_layout_columns(self, paths: list[str], rows: np.ndarray | None = None,
                              size: int | None = None) -> dict[str, np.ndarray] | None:
        """Columns of the messages ``rows`` (all ``size`` bytes; default: every message, if all have one size) read
        at fixed byte offsets, or None when the layout cannot be verified.

        The offset of each field is where the little-endian bytes of its value, decoded from the
        first message, sit in that message; of several such places, the one whose bytes equal the
        decoded value in up to 32 messages spread over the rows. Every column is then checked against a
        full decode of those (a field always equal to another reads the same either way).
        """
        if rows is None:
            size = len(self.payloads[0]) if self.payloads else 0
            if any(len(p) != size for p in self.payloads):
                return None
            rows = np.arange(len(self.payloads))
        n = rows.size
        first = self.payloads[int(rows[0])] if n else b""
        if n < 64 or first[1:2] != b"\x01":
            return None
        decode = self._decoder()
        try:
            probes = [int(rows[k]) for k in np.unique(np.linspace(0, n - 1, PROBES).astype(int))]
            decoded = {k: decode(self.payloads[k]) for k in probes}
            reference = decoded[probes[0]]
            table = np.frombuffer(b"".join(self.payloads[k] for k in rows.tolist()), dtype=np.uint8).reshape(n, size)
            out = {}
            for path in paths:
                value = field_value(reference, path)
                if isinstance(value, float):
                    fmt = "<d"
                elif isinstance(value, int) and not isinstance(value, bool):
                    fmt = "<i"
                else:
                    return None
                width = struct.calcsize(fmt)
                pattern = b"(?=" + re.escape(struct.pack(fmt, value)) + b")"  # overlapping occurrences too
                candidates = [m.start() for m in re.finditer(pattern, self.payloads[probes[0]])]
                found = next((at for at in candidates if all(
                    struct.unpack_from(fmt, self.payloads[k], at)[0] == field_value(decoded[k], path)
                    for k in decoded)), None)
                if found is None:
                    return None
                raw = np.ascontiguousarray(table[:, found:found + width]).view(fmt).ravel()
                out[path] = raw.astype(np.float64 if fmt == "<d" else np.int64)
        except Exception:
            return None
        return out


# --------------------------------------------------------------------------- the bag

@dataclass
class Bag:
    """A recording read back: per-topic messages, metadata records, and what could not be read."""

    path: Path
    profile: str
    topics: dict[str, TopicMessages]
    metadata: dict[str, dict[str, str]]
    complete: bool  #: the footer was reached and the summary checks: nothing cut off the end
    problems: list[str] = field(default_factory=list)  #: what was skipped, one line each
    lost: dict[str, int] = field(default_factory=dict)  #: topic -> messages the file had but could not give
    directory_metadata: dict[str, Any] | None = None  #: a bag directory's metadata.yaml

    def rosbag2_metadata(self) -> dict[str, Any] | None:
        """The parsed rosbag2 bag metadata of the file's ``rosbag2`` record, if the recording was closed properly."""
        record = self.metadata.get(ROSBAG2_METADATA)
        if record is None:
            return None
        try:
            parsed = yaml.safe_load(record.get("serialized_metadata", ""))
        except yaml.YAMLError:
            return None
        return parsed if isinstance(parsed, dict) else None

    def counts(self) -> dict[str, int]:
        """Messages per topic."""
        return {name: len(t) for name, t in self.topics.items()}

    def recorder_missing(self) -> dict[str, int] | None:
        """{topic: messages the publishers sent that the recorder did not get}, as the recording says, or None."""
        return missing_of(self.directory_metadata) or missing_of(self.rosbag2_metadata())


def _parse(record_type: Any, body: bytes | memoryview) -> Any:
    return record_type.read(ReadDataStream(io.BytesIO(bytes(body))))


def _decompress(compression: str, data: bytes | memoryview | mmap.mmap, size: int) -> bytes:
    """A chunk's records, uncompressed with the libraries ``mcap`` itself reads with (its dependencies)."""
    if compression == "":
        return bytes(data)
    if compression == "zstd":
        return mcap_stream.zstandard.ZstdDecompressor().decompress(bytes(data), max_output_size=size)
    if compression == "lz4":
        return mcap_stream.lz4.decompress(bytes(data))
    raise ValueError(f"unknown compression {compression!r}")


class _Walker:
    """One pass over the records of an MCAP file (held in memory or mapped)."""

    def __init__(self, data: bytes | mmap.mmap, wanted: set[str] | None) -> None:
        self.data = data
        self.wanted = wanted
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.sinks: dict[int, TopicMessages | None] = {}
        self.topics: dict[str, TopicMessages] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.profile = ""
        self.problems: list[str] = []
        self.skipped_by_channel: Counter[int] = Counter()
        self.skipped_chunks = 0
        self.footer = False
        self.data_end = False
        self.summary_start = 0

    # the summary: channels and statistics, if it checks
    def summary(self) -> Statistics | None:
        data, end = self.data, len(self.data)
        footer_at = end - len(MAGIC) - 9 - 20
        if footer_at < len(MAGIC) or data[end - len(MAGIC):end] != MAGIC or data[footer_at] != Opcode.FOOTER:
            return None
        summary_start, _, crc = struct.unpack_from("<QQI", data, footer_at + 9)
        if not len(MAGIC) <= summary_start <= footer_at:
            return None
        if crc and zlib.crc32(data[footer_at:footer_at + 9 + 16], zlib.crc32(data[summary_start:footer_at])) != crc:
            self.problems.append("summary section fails its CRC: not used")
            return None
        self.summary_start = summary_start
        statistics = None
        pos = summary_start
        while pos + 9 <= footer_at:
            opcode, length = _RECORD.unpack_from(data, pos)
            body = data[pos + 9:pos + 9 + length]
            if opcode == Opcode.SCHEMA:
                schema = _parse(Schema, body)
                self.schemas.setdefault(schema.id, schema)
            elif opcode == Opcode.CHANNEL:
                channel = _parse(Channel, body)
                self.channels.setdefault(channel.id, channel)
            elif opcode == Opcode.STATISTICS:
                statistics = _parse(Statistics, body)
            pos += 9 + length
        return statistics

    def sink(self, channel_id: int) -> TopicMessages | None:
        if channel_id in self.sinks:
            return self.sinks[channel_id]
        channel = self.channels.get(channel_id)
        topic = None
        if channel is not None and (self.wanted is None or channel.topic in self.wanted):
            topic = self.topics.get(channel.topic)
            schema = self.schemas.get(channel.schema_id)
            if topic is None and schema is not None and schema.encoding == SchemaEncoding.ROS2 \
                    and channel.message_encoding == MessageEncoding.CDR:
                topic = self.topics[channel.topic] = TopicMessages(channel.topic, schema.name, schema.data.decode(),
                                                                   dict(channel.metadata))
        if channel is not None:
            self.sinks[channel_id] = topic  # a channel not known yet may still be defined later
        return topic

    def records(self, data: bytes | memoryview | mmap.mmap, start: int, end: int, in_chunk: bool) -> int:
        """Handle the records in data[start:end]; returns where it stopped: ``end``, past a DataEnd or Footer, or
        at the first record that makes no sense (runs past ``end``, unknown opcode, does not parse)."""
        pos = start
        record_head, message_head, sinks = _RECORD, _MESSAGE, self.sinks
        while pos + 9 <= end:
            opcode, length = record_head.unpack_from(data, pos)
            body_at, next_at = pos + 9, pos + 9 + length
            if next_at > end:
                return pos
            if opcode == Opcode.MESSAGE and length >= 22:
                channel_id, sequence, log_time, _ = message_head.unpack_from(data, body_at)
                topic = sinks[channel_id] if channel_id in sinks else self.sink(channel_id)
                if topic is not None:
                    topic.log_times.append(log_time)
                    topic.payloads.append(bytes(data[body_at + 22:next_at]))
                    topic.sequences.append(sequence)
            elif opcode not in _KNOWN or opcode == Opcode.MESSAGE:
                return pos
            else:
                try:
                    self.record(data, opcode, pos, next_at, in_chunk)
                except _EndOfDataError:
                    return next_at
                except Exception:
                    return pos
            pos = next_at
        return pos

    def record(self, data: Any, opcode: int, at: int, next_at: int, in_chunk: bool) -> None:
        """One record other than a message."""
        from mcap.records import Header, Metadata

        body = slice(at + 9, next_at)
        if opcode == Opcode.CHUNK and not in_chunk:
            self.chunk(at, at + 9, next_at)
        elif opcode == Opcode.SCHEMA:
            schema = _parse(Schema, data[body])
            self.schemas[schema.id] = schema
        elif opcode == Opcode.CHANNEL:
            channel = _parse(Channel, data[body])
            self.channels[channel.id] = channel
            self.sinks.pop(channel.id, None)
        elif opcode == Opcode.METADATA and not in_chunk:
            record = _parse(Metadata, data[body])
            self.metadata[record.name] = dict(record.metadata)
        elif opcode == Opcode.HEADER and not in_chunk:
            self.profile = _parse(Header, data[body]).profile
        elif opcode == Opcode.DATA_END and not in_chunk:
            self.data_end = True
            raise _EndOfDataError
        elif opcode == Opcode.FOOTER and not in_chunk:
            self.footer = True
            raise _EndOfDataError

    def chunk(self, at: int, body_at: int, end: int) -> None:
        data = self.data
        problem = ""
        try:
            start_ns, end_ns, size, crc = _CHUNK.unpack_from(data, body_at)
            (name_length,) = struct.unpack_from("<I", data, body_at + 28)
            compression = bytes(data[body_at + 32:body_at + 32 + name_length]).decode()
            (payload_length,) = struct.unpack_from("<Q", data, body_at + 32 + name_length)
            payload_at = body_at + 40 + name_length
            if payload_at + payload_length != end:
                raise ValueError("its lengths disagree")
            records = _decompress(compression, data[payload_at:end], size)
            if len(records) != size:
                raise ValueError(f"{len(records)} bytes uncompressed, its header says {size}")
            if crc and zlib.crc32(records) != crc:
                raise ValueError("CRC mismatch")
        except Exception as exc:
            problem = str(exc) or type(exc).__name__
        else:
            before = {t.name: len(t) for t in self.topics.values()}
            stop = self.records(records, 0, len(records), in_chunk=True)
            if stop == len(records):
                return
            for topic in self.topics.values():  # a record that makes no sense: the chunk is not taken at all
                n = before.get(topic.name, 0)
                del topic.log_times[n:], topic.payloads[n:], topic.sequences[n:]
            problem = f"a record at byte {stop} of its {len(records)} makes no sense"
        self.skipped_chunks += 1
        held = self.indexed_after(end)
        span = f", log times {start_ns * 1e-9:.3f}..{end_ns * 1e-9:.3f} s" if "start_ns" in locals() else ""
        detail = ", ".join(f"{self.channels[c].topic} {n}" for c, n in sorted(held.items()) if c in self.channels)
        self.problems.append(f"skipped the chunk at byte {at} ({end - at} bytes{span}): {problem}"
                             + (f"; it held {detail}" if detail else ""))
        for channel_id, n in held.items():
            self.skipped_by_channel[channel_id] += n

    def indexed_after(self, pos: int) -> dict[int, int]:
        """Messages per channel the message-index records right after a chunk list (which end at ``pos``)."""
        data, held = self.data, {}
        while pos + 15 <= len(data) and data[pos] == Opcode.MESSAGE_INDEX:
            (length,) = struct.unpack_from("<Q", data, pos + 1)
            if pos + 9 + length > len(data) or length < 6:
                break
            channel_id, entries = struct.unpack_from("<HI", data, pos + 9)
            held[channel_id] = held.get(channel_id, 0) + entries // 16
            pos += 9 + length
        return held

    def resync(self, pos: int, end: int) -> int | None:
        """The next position after ``pos`` where a chunk record checks (CRC), or None."""
        data = self.data
        at = pos + 1
        while True:
            at = data.find(bytes([Opcode.CHUNK]), at, end)
            if at < 0 or at + 9 > end:
                return None
            (length,) = struct.unpack_from("<Q", data, at + 1)
            if at + 9 + length <= end:
                try:
                    size, crc = struct.unpack_from("<QI", data, at + 9 + 16)
                    (name_length,) = struct.unpack_from("<I", data, at + 9 + 28)
                    compression = bytes(data[at + 9 + 32:at + 9 + 32 + name_length]).decode()
                    payload_at = at + 9 + 40 + name_length
                    records = _decompress(compression, data[payload_at:at + 9 + length], size)
                    if crc and zlib.crc32(records) == crc and len(records) == size:
                        return at
                except Exception:
                    pass
            at += 1


def read_bag(path: str | os.PathLike, topics: Iterable[str] | None = None) -> Bag:
    """Read a recording (bag directory or .mcap file) for everything intact in it (see the module docstring).

    Only messages of ``topics`` (all when None) are kept. Raises :class:`NotARecordingError` for a file that
    is not MCAP; any damage after the magic is skipped and listed in :attr:`Bag.problems`.
    """
    layout = BagLayout.for_input(path)
    directory = read_metadata_yaml(layout.metadata) if layout.metadata is not None else None
    with open(layout.mcap, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        if size < len(MAGIC) or f.read(len(MAGIC)) != MAGIC:
            raise NotARecordingError(f"{layout.mcap}: not an MCAP recording (it does not start with the MCAP magic)")
        data = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
    try:
        return _read(layout, data, None if topics is None else set(topics), directory)
    finally:
        data.close()


def _read(layout: BagLayout, data: mmap.mmap, wanted: set[str] | None, directory: dict[str, Any] | None) -> Bag:
    walker = _Walker(data, wanted)
    statistics = walker.summary()
    end = walker.summary_start or len(data)
    pos = len(MAGIC)
    while True:
        stop = walker.records(data, pos, end, in_chunk=False)
        if walker.footer or walker.data_end:
            break
        if stop >= end:
            if statistics is None:
                walker.problems.append("the file ends early: no summary or footer (writer killed or file cut); "
                                       "every complete record was read")
            break
        following = walker.resync(stop, end)
        if following is None:
            if end == len(data):
                walker.problems.append(f"the file ends early: its last {len(data) - stop} bytes are an incomplete "
                                       "or damaged record (writer killed or file cut)")
            else:
                walker.problems.append(f"skipped bytes {stop}..{end}: damaged records, none readable after them")
            break
        walker.problems.append(f"skipped bytes {stop}..{following}: damaged records")
        pos = following
    if walker.data_end and statistics is None and not walker.footer:
        walker.problems.append("the file ends early: its summary or footer is cut or damaged (not used); "
                               "every message before it was read")
    complete = statistics is not None
    lost: dict[str, int] = {}
    if statistics is not None:
        counts = statistics.channel_message_counts.items()
    else:
        counts = walker.skipped_by_channel.items()
    for channel_id, n in counts:
        channel = walker.channels.get(channel_id)
        if channel is None or (wanted is not None and channel.topic not in wanted):
            continue
        got = len(walker.topics[channel.topic]) if statistics is not None and channel.topic in walker.topics else 0
        if n > got:
            lost[channel.topic] = lost.get(channel.topic, 0) + n - got
    return Bag(layout.root, walker.profile, walker.topics, walker.metadata, complete, walker.problems, lost,
               directory)


def message_counts(bag: Bag) -> Mapping[str, int]:
    """Messages per topic (kept for callers of the older API)."""
    return bag.counts()
