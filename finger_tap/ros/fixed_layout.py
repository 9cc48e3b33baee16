"""Serialized messages of one fixed layout, encoded and decoded at known byte offsets, for 1 kHz streams.

rclpy converts every message to and from a Python object (measured 13-22 us a message);
publishing and taking serialized bytes skips that (2-10 us). A finger_tap stream always has the
same layout (one joint named ``mcp``; a fixed-size array with its own ``layout.dim``), so its
CDR bytes are a constant frame with the values at fixed offsets: :class:`FixedLayout` finds
those offsets once, by serializing the node's own template with a distinct sentinel in each
field, then encodes a batch of values in one array operation and decodes a message with a
comparison of the constant bytes and one ``struct`` unpack. A message that is not in that
layout (a hand-typed ``ros2 topic pub``, another publisher's, a malformed one) is not
decoded here: :meth:`FixedLayout.values` returns None and the caller deserializes it and
checks every field.
"""

from __future__ import annotations

import copy
import struct
from collections.abc import Sequence
from typing import Any

import numpy as np
from rclpy.serialization import serialize_message

#: Distinct sentinels per field: float64 values no message holds, and int32 ones.
_FLOAT_SENTINEL = 0x5A17C0FFEE000
_INT_SENTINEL = 0x5A17C000
#: numpy dtype of each struct format.
_DTYPES = {"<d": "<f8", "<i": "<i4", "<I": "<u4"}


def _set(message: Any, path: str, value: Any) -> None:
    """Set the field at ``path`` (``header.stamp.sec``, ``position[0]``, ``data[3]``) of a message."""
    *parents, last = path.split(".")
    for name in parents:
        message = getattr(message, name)
    if last.endswith("]"):
        name, index = last[:-1].split("[")
        getattr(message, name)[int(index)] = value
    else:
        setattr(message, last, value)


class FixedLayout:
    """The serialized form of ``template`` with its ``fields`` (path, struct format '<d' / '<i' / '<I') as values."""

    def __init__(self, template: Any, fields: Sequence[tuple[str, str]]):
        frame = serialize_message(template)
        if frame[:2] != b"\x00\x01":  # CDR little endian
            raise RuntimeError(f"unexpected CDR encapsulation {frame[:4]!r}")
        probe = copy.deepcopy(template)
        sentinels = []
        for i, (path, fmt) in enumerate(fields):
            value = float.fromhex(f"0x1.{_FLOAT_SENTINEL + i:013x}p-999") if fmt == "<d" else _INT_SENTINEL + i
            _set(probe, path, value)
            sentinels.append(struct.pack(fmt, value))
        marked = serialize_message(probe)
        if len(marked) != len(frame):
            raise ValueError("the template's layout changes with its values")
        self.size = len(frame)  #: bytes per message
        self.offsets = [marked.index(s) for s in sentinels]  #: byte offset of each field
        self._format = struct.Struct("<" + "".join(f[1:] for _, f in fields)) if self._contiguous(fields) else None
        self._fields = [struct.Struct(fmt) for _, fmt in fields]
        spans = sorted((at, at + s.size) for at, s in zip(self.offsets, self._fields, strict=True))
        edges = [0, *(x for span in spans for x in span), self.size]
        self._constant = [(a, b, frame[a:b]) for a, b in zip(edges[::2], edges[1::2], strict=True) if b > a]
        self._frame = np.frombuffer(frame, dtype=np.uint8)

    def _contiguous(self, fields: Sequence[tuple[str, str]]) -> bool:
        """Whether the fields lie back to back in order (one unpack reads them all)."""
        at = self.offsets[0]
        for offset, (_, fmt) in zip(self.offsets, fields, strict=True):
            if offset != at:
                return False
            at += struct.calcsize(fmt)
        return True

    def encode(self, rows: np.ndarray) -> list[bytes]:
        """Serialized messages of ``rows`` (n, number of fields): the template with each row's values."""
        rows = np.asarray(rows)
        buffer = np.repeat(self._frame[None, :], rows.shape[0], axis=0)
        for k, (at, field) in enumerate(zip(self.offsets, self._fields, strict=True)):
            column = np.ascontiguousarray(rows[:, k], dtype=_DTYPES[field.format])
            buffer[:, at:at + field.size] = column.view(np.uint8).reshape(-1, field.size)
        blob = buffer.tobytes()
        return [blob[i:i + self.size] for i in range(0, len(blob), self.size)]

    def values(self, data: bytes) -> tuple | None:
        """The field values of a serialized message in this layout, or None if it is not (decode it the slow way)."""
        if len(data) != self.size:
            return None
        for a, b, constant in self._constant:
            if data[a:b] != constant:
                return None
        if self._format is not None:
            return self._format.unpack_from(data, self.offsets[0])
        return tuple(field.unpack_from(data, at)[0] for at, field in zip(self.offsets, self._fields, strict=True))
