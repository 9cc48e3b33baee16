"""Writing rosbag2-compatible MCAP: what ``ros2 bag record -s mcap`` writes, safe against a full disk.

:class:`BagWriter` writes profile ``ros2``, one ``ros2msg`` schema per type holding the complete
concatenated definition (:mod:`finger_tap.io.message_definitions`), ``cdr`` channels carrying
``offered_qos_profiles`` and ``topic_type_hash``, compressed chunks (CRC32 of their uncompressed
records) each followed by its message indexes, and on close the ``rosbag2`` metadata record, the
summary (schemas, channels, statistics, chunk and metadata indexes, summary offsets) and the
footer. Schema and channel records sit in the data section outside the chunks, so a damaged chunk
never takes the definitions of the others with it. The output is either a bare ``.mcap`` file or a
bag directory (:mod:`finger_tap.io.bag_directory`: ``metadata.yaml`` beside ``<name>_0.mcap``).

Every write goes straight to the OS (no Python buffer): a process killed with SIGKILL loses only the
chunk it was filling. **A full disk** (ENOSPC, EDQUOT, EFBIG) loses nothing that was handed to
:meth:`BagWriter.write`: after each chunk the writer keeps disk space allocated beyond the end
of the file (``fallocate`` with ``FALLOC_FL_KEEP_SIZE``) for one more chunk and the summary. When
that allocation fails, the chunk being filled and the summary are written into what is still
allocated, the file is finalized and :class:`DiskFullError` is raised; every later ``write`` raises it
again. Where the file system cannot allocate ahead, an ENOSPC write is cut back to the last
complete record and the writer still tries to finalize; if even that fails, the file ends at its
last complete chunk, which :func:`finger_tap.io.bag_reader.read_bag` reads.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import os
import struct
import zlib
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.well_known import MessageEncoding, SchemaEncoding

from finger_tap.errors import InputError
from finger_tap.io.bag_directory import BagLayout
from finger_tap.io.bag_metadata import ROSBAG2_METADATA, BagSummary, QosOffer, TopicRecord, qos_profiles_yaml
from finger_tap.io.message_definitions import message_definition

#: Default chunk size, bytes of uncompressed records (as ``ros2 bag record``'s MCAP plugin).
DEFAULT_CHUNK_SIZE = 1024 * 1024
MAGIC = b"\x89MCAP0\r\n"
LIBRARY = "finger_tap bag_writer"
#: errno values that mean "no room": the recording stops, finalized.
NO_ROOM = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG})
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, log time, publish time
_CHUNK_HEAD = struct.Struct("<BQQQQI")  # opcode, length, start, end, uncompressed size, uncompressed crc
_FALLOC_FL_KEEP_SIZE = 1


class DiskFullError(OSError):
    """The disk (or quota, or file size limit) is full: the recording stopped; the message says what it holds."""


class _NoRoomError(Exception):
    """A write found no room; the file was cut back to its last complete record."""

    def __init__(self, cause: OSError) -> None:
        super().__init__(str(cause))
        self.cause = cause


def _compressor(kind: str) -> Any:
    """The compression function of a chunk: the libraries ``mcap`` itself compresses with (its dependencies)."""
    from mcap import writer as mcap_writer

    if kind == "zstd":
        return mcap_writer.zstandard.ZstdCompressor().compress
    if kind == "lz4":
        return mcap_writer.lz4.frame.compress
    return None


class _Allocator:
    """``fallocate(fd, FALLOC_FL_KEEP_SIZE, ...)``: disk blocks beyond the end of a file, without growing it."""

    def __init__(self) -> None:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        self._call = getattr(libc, "fallocate64", None) or getattr(libc, "fallocate", None)
        if self._call is not None:
            self._call.argtypes = (ctypes.c_int, ctypes.c_int, ctypes.c_int64, ctypes.c_int64)
            self._call.restype = ctypes.c_int

    def allocate(self, fd: int, offset: int, length: int) -> bool | None:
        """True when allocated, False when there is no room, None when the file system cannot do it."""
        if self._call is None:
            return None
        if self._call(fd, _FALLOC_FL_KEEP_SIZE, offset, length) == 0:
            return True
        code = ctypes.get_errno()
        if code in NO_ROOM:
            return False
        return None  # EOPNOTSUPP, ENOSYS, EINVAL: no allocation ahead on this file system


class BagWriter:
    """Writes one rosbag2-compatible recording (see the module docstring).

    ``output`` is a ``.mcap`` file or a bag directory (any other name; it must not exist or be
    empty). ``chunk_size`` (bytes) bounds what is held in memory: the chunk being filled. Use as a
    context manager or call :meth:`close`, which finalizes the file (and writes ``metadata.yaml``).
    """

    def __init__(self, output: str | os.PathLike, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 compression: str = "zstd") -> None:
        if chunk_size <= 0:
            raise InputError(f"chunk_size must be a positive number of bytes, got {chunk_size}")
        if compression not in ("zstd", "lz4", "none"):
            raise InputError(f"compression must be one of zstd, lz4, none, got {compression!r}")
        self.layout = BagLayout.for_output(output)
        self.layout.create()
        self.path = self.layout.mcap  #: the .mcap file
        self.chunk_size = chunk_size
        self._compression = "" if compression == "none" else compression
        self._compress = _compressor(compression)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._allocator = _Allocator()
        self._can_allocate = True
        self._reserved_end = 0
        self._offset = 0  #: bytes in the file (every one of them complete records)
        self._schemas: dict[str, Schema] = {}
        self._channels: dict[str, Channel] = {}
        self._topics: dict[str, TopicRecord] = {}
        self._by_channel: dict[int, TopicRecord] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._start_ns: int | None = None
        self._end_ns = 0
        self._new_chunk()
        self.missing: dict[str, int] = {}  #: set by the caller: messages the publishers sent that are not here
        #: or, when set, asked whenever the metadata is written (the file can be finalized early, by a full disk)
        self.missing_source: Callable[[], Mapping[str, int]] | None = None
        self.stopped: DiskFullError | None = None  #: why writing stopped before close, if it did
        self._stop_reason = ""
        self.finalized = False  #: the summary and footer are written
        self._closed = False
        builder = RecordBuilder()
        Header("ros2", LIBRARY).write(builder)
        try:
            self._write_raw(MAGIC + builder.end())
            room = self._reserve()
        except _NoRoomError as exc:
            room, cause = False, exc.cause
        else:
            cause = None
        if not room:
            os.close(self._fd)
            reason = os.strerror(cause.errno) if cause is not None else "No space left on device"
            raise DiskFullError(errno.ENOSPC, f"{reason}: {self.path}: not enough free space to start a recording "
                           f"(it keeps {2 * chunk_size + 65536 + self._summary_bound()} bytes allocated ahead)")

    # ------------------------------------------------------------------ bookkeeping

    @property
    def message_count(self) -> int:
        """Messages written so far (the chunk being filled included)."""
        return sum(t.count for t in self._topics.values()) + self._chunk_messages

    def counts(self) -> dict[str, int]:
        """Messages written so far per topic (the chunk being filled included)."""
        out = {name: t.count for name, t in self._topics.items()}
        for channel_id, entries in self._chunk_index.items():
            name = self._by_channel[channel_id].name
            out[name] += len(entries) // 2
        return out

    def summary(self) -> BagSummary:
        """The bag metadata of what the file holds."""
        return BagSummary([TopicRecord(t.name, t.type_name, t.qos_yaml, t.type_hash, t.count)
                           for t in self._topics.values()],
                          self._start_ns or 0, self._end_ns, [self.path.name],
                          dict(self.missing_source() if self.missing_source is not None else self.missing),
                          self._stop_reason)

    # ------------------------------------------------------------------ topics and messages

    def add_topic(self, name: str, type_name: str, offers: Sequence[QosOffer] = (), type_hash: str = "") -> None:
        """Register a topic (``type_name`` like ``sensor_msgs/msg/JointState``) before writing to it."""
        if name in self._topics:
            return
        self._check_open()
        builder = RecordBuilder()
        schema = self._schemas.get(type_name)
        if schema is None:
            schema = Schema(id=len(self._schemas) + 1, name=type_name, encoding=SchemaEncoding.ROS2,
                            data=message_definition(type_name).encode())
            schema.write(builder)
        qos_yaml = qos_profiles_yaml(offers)
        channel = Channel(id=len(self._channels) + 1, topic=name, message_encoding=MessageEncoding.CDR,
                          schema_id=schema.id, metadata={"offered_qos_profiles": qos_yaml,
                                                         "topic_type_hash": type_hash})
        channel.write(builder)
        self._write_data(builder.end())  # outside the chunks: a damaged chunk keeps no channel from the others
        self._schemas[type_name] = schema
        self._channels[name] = channel
        topic = TopicRecord(name, type_name, qos_yaml, type_hash)
        self._topics[name] = topic
        self._by_channel[channel.id] = topic

    def has_topic(self, name: str) -> bool:
        return name in self._topics

    def write(self, topic: str, data: bytes, log_time: int, publish_time: int | None = None,
              sequence: int = 0) -> None:
        """Append one serialized (CDR) message; times in ns (log time = receive time).

        Raises :class:`DiskFullError` when the disk is full; the file then holds every message given so
        far, finalized where the file system allowed it (:attr:`finalized`).
        """
        self._check_open()
        channel_id = self._channels[topic].id
        parts = self._chunk_parts
        entries = self._chunk_index.get(channel_id)
        if entries is None:
            entries = self._chunk_index[channel_id] = []
        entries += (log_time, self._chunk_length)
        head = _MESSAGE_HEAD.pack(Opcode.MESSAGE, 22 + len(data), channel_id, sequence & 0xFFFFFFFF, log_time,
                                  log_time if publish_time is None else publish_time)
        parts.append(head)
        parts.append(data)
        self._chunk_length += 31 + len(data)
        self._chunk_messages += 1
        if self._chunk_messages == 1:
            self._chunk_start = self._chunk_end = log_time
        elif log_time < self._chunk_start:
            self._chunk_start = log_time
        elif log_time > self._chunk_end:
            self._chunk_end = log_time
        if self._chunk_length >= self.chunk_size:
            self._flush_chunk()

    def flush(self) -> None:
        """Write the chunk being filled now (smaller chunks compress less well)."""
        self._check_open()
        self._flush_chunk()

    # ------------------------------------------------------------------ closing

    def close(self) -> None:
        """Write the last chunk, the rosbag2 metadata record, the summary and the footer (and for a bag directory
        its metadata.yaml); idempotent. Raises :class:`DiskFullError` if the disk fills up while closing (a stop
        already raised by :meth:`write` is not raised again)."""
        if self._closed:
            return
        self._closed = True
        full: DiskFullError | None = None
        try:
            if self.stopped is None:
                try:
                    self._flush_chunk()
                    self._finish()
                except _NoRoomError as exc:
                    full = self._stopped_by(exc.cause)
                except DiskFullError as exc:
                    full = exc
        finally:
            self._release()
            os.close(self._fd)
        try:
            self.layout.write_metadata(self.summary())
        except OSError as exc:
            if exc.errno not in NO_ROOM:
                raise
            full = full or DiskFullError(exc.errno, f"{os.strerror(exc.errno)}: {self.layout.metadata} not written; "
                                    f"{self.path} is complete")
        if full is not None:
            raise full

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ internals

    def _check_open(self) -> None:
        if self.stopped is not None:
            raise self.stopped
        if self._closed:
            raise ValueError(f"{self.path}: the recording is closed")

    def _new_chunk(self) -> None:
        self._chunk_parts: list[bytes] = []
        self._chunk_index: dict[int, list[int]] = {}  # channel -> flat [log_time, offset, ...]
        self._chunk_length = 0
        self._chunk_messages = 0
        self._chunk_start = self._chunk_end = 0

    def _chunk_bytes(self) -> tuple[bytes, ChunkIndex]:
        """The chunk record and its message indexes, as they go to the file at the current offset."""
        records = b"".join(self._chunk_parts)
        payload = self._compress(records) if self._compress is not None else records
        compression = self._compression.encode()
        head = _CHUNK_HEAD.pack(Opcode.CHUNK, 8 * 3 + 4 + 4 + len(compression) + 8 + len(payload),
                                self._chunk_start, self._chunk_end, len(records), zlib.crc32(records))
        chunk = b"".join((head, struct.pack("<I", len(compression)), compression, struct.pack("<Q", len(payload)),
                          payload))
        indexes, offsets = [], {}
        position = self._offset + len(chunk)
        for channel_id, flat in self._chunk_index.items():
            body = struct.pack(f"<HI{len(flat)}Q", channel_id, 8 * len(flat), *flat)
            record = struct.pack("<BQ", Opcode.MESSAGE_INDEX, len(body)) + body
            offsets[channel_id] = position
            position += len(record)
            indexes.append(record)
        index = ChunkIndex(message_start_time=self._chunk_start, message_end_time=self._chunk_end,
                           chunk_start_offset=self._offset, chunk_length=len(chunk),
                           message_index_offsets=offsets, message_index_length=position - self._offset - len(chunk),
                           compression=self._compression, compressed_size=len(payload),
                           uncompressed_size=len(records))
        return chunk + b"".join(indexes), index

    def _flush_chunk(self) -> None:
        if not self._chunk_messages:
            return
        data, index = self._chunk_bytes()
        room = self._reserve(len(data))
        self._write_data(data)
        self._chunk_indexes.append(index)
        for channel_id, flat in self._chunk_index.items():
            self._by_channel[channel_id].count += len(flat) // 2
        self._start_ns = self._chunk_start if self._start_ns is None else min(self._start_ns, self._chunk_start)
        self._end_ns = max(self._end_ns, self._chunk_end)
        self._new_chunk()
        if not room:  # the disk is full: what was allocated ahead takes the summary
            self._stop(None)

    def _summary_bound(self) -> int:
        """Bytes the metadata record, the summary and the footer can take, at most."""
        definitions = sum(len(s.data) + len(s.name) + 32 for s in self._schemas.values())
        channels = sum(sum(len(k) + len(v) + 8 for k, v in c.metadata.items()) + len(c.topic) + 64
                       for c in self._channels.values())
        per_chunk = 128 + 10 * len(self._channels)
        return 16384 + 2 * (definitions + channels) + per_chunk * (len(self._chunk_indexes) + 2) \
            + 1024 * len(self._topics)

    def _reserve(self, pending: int = 0) -> bool:
        """Keep room allocated past the end for ``pending`` bytes, one more chunk and the summary.

        False when the disk has no room for that any more (what was allocated before still holds
        ``pending`` and the summary, by the same rule applied at the last chunk).
        """
        if not self._can_allocate:
            return True
        want = self._offset + pending + 2 * self.chunk_size + 65536 + self._summary_bound()
        if want <= self._reserved_end:
            return True
        result = self._allocator.allocate(self._fd, self._offset, want - self._offset)
        if result is None:
            self._can_allocate = False
            return True
        if result:
            self._reserved_end = want
        return result

    def _release(self) -> None:
        """Give back what was allocated past the end of the file."""
        try:
            os.ftruncate(self._fd, self._offset)
        except OSError:
            pass

    def _write_data(self, data: bytes) -> None:
        """Append ``data`` (whole records) to the data section; on no room, stop (finalize or cut back)."""
        try:
            self._write_raw(data)
        except _NoRoomError as exc:
            self._stop(exc.cause)

    def _write_raw(self, data: bytes) -> None:
        """Append ``data``; on no room, cut the file back to where it was and raise :class:`_NoRoomError`."""
        view = memoryview(data)
        written = 0
        try:
            while written < len(view):
                written += os.write(self._fd, view[written:])
        except OSError as exc:
            if exc.errno not in NO_ROOM:
                raise
            os.ftruncate(self._fd, self._offset)
            os.lseek(self._fd, self._offset, os.SEEK_SET)
            raise _NoRoomError(exc) from exc
        self._offset += len(view)

    def _stop(self, cause: OSError | None) -> None:
        """Writing stops here: finalize what the file holds if there is room, and raise :class:`DiskFullError`."""
        raise self._stopped_by(cause)

    def _stopped_by(self, cause: OSError | None) -> DiskFullError:
        dropped = self._chunk_messages
        self._new_chunk()  # what was not written yet (nothing, when allocated ahead) is given up
        held = sum(t.count for t in self._topics.values())
        reason = os.strerror(cause.errno) if cause is not None and cause.errno else "No space left on device"
        span = f"{(self._end_ns - (self._start_ns or 0)) * 1e-9:.3f} s" if self._start_ns is not None else "0 s"
        self._stop_reason = f"{reason}: recording stopped at {self._offset} bytes with {held} messages ({span})"
        if dropped:
            self._stop_reason += f"; the last {dropped} messages received could not be written"
        try:
            self._finish()
            state = "finalized"
        except _NoRoomError:
            state = "not finalized (no room for the summary: readable up to its last complete chunk)"
        self.stopped = DiskFullError(errno.ENOSPC, f"{self._stop_reason}; {self.path} is {state}")
        return self.stopped

    def _finish(self) -> None:
        """The rosbag2 metadata record, DataEnd, the summary, the footer and the closing magic."""
        if self.finalized:
            return
        mark = self._offset
        builder = RecordBuilder()
        metadata_offset = self._offset
        Metadata(ROSBAG2_METADATA, {"serialized_metadata": self.summary().serialized()}).write(builder)
        metadata_length = builder.count
        self._write_raw(builder.end())
        builder = RecordBuilder()
        DataEnd(0).write(builder)
        data_end = builder.end()
        summary_start = self._offset + len(data_end)
        summary = RecordBuilder()
        groups: list[SummaryOffset] = []

        def group(opcode: int, records: Sequence[Any]) -> None:
            if not records:
                return
            start = summary.count
            for record in records:
                record.write(summary)
            groups.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                        group_length=summary.count - start))

        counts: Mapping[int, int] = {cid: t.count for cid, t in self._by_channel.items()}
        group(Opcode.SCHEMA, list(self._schemas.values()))
        group(Opcode.CHANNEL, list(self._channels.values()))
        group(Opcode.STATISTICS, [Statistics(
            message_count=sum(counts.values()), schema_count=len(self._schemas), channel_count=len(self._channels),
            attachment_count=0, metadata_count=1, chunk_count=len(self._chunk_indexes),
            message_start_time=self._start_ns or 0, message_end_time=self._end_ns,
            channel_message_counts=dict(counts))])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.METADATA_INDEX, [MetadataIndex(offset=metadata_offset, length=metadata_length,
                                                    name=ROSBAG2_METADATA)])
        offsets_start = summary_start + summary.count
        for offset in groups:
            offset.write(summary)
        summary_bytes = summary.end()
        footer_head = struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, offsets_start)
        crc = zlib.crc32(footer_head, zlib.crc32(summary_bytes))
        footer = RecordBuilder()
        Footer(summary_start=summary_start, summary_offset_start=offsets_start, summary_crc=crc).write(footer)
        try:
            self._write_raw(data_end + summary_bytes + footer.end() + MAGIC)
        except _NoRoomError:
            os.ftruncate(self._fd, mark)  # without the metadata record too: the file ends at its last chunk
            os.lseek(self._fd, mark, os.SEEK_SET)
            self._offset = mark
            raise
        self.finalized = True

