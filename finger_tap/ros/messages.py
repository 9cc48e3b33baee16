"""Layouts of finger_tap's topics, their codecs, and the one mechanism that rejects bad messages.

Every node builds its outgoing messages from the templates here and decodes incoming
ones with the ``decode_*`` functions, which raise :class:`MessageError` naming what is
wrong; :class:`Rejections` counts those and logs a throttled warning, so bad input is
never fatal. Layouts (``std_msgs/msg/Float64MultiArray``):

- ``muscle_excitation``: dim ``muscle`` (2): u of flexor, extensor, each in [0, 1].
- ``muscle_states``: dims ``muscle`` (2) x ``excitation,activation,fiber_length,fiber_velocity,tendon_force``
  (5), row-major; units 1, 1, m, m/s (negative shortening), N.
- ``excitation_coefficients``: ``data_offset`` 2 with data[0] = frequency (Hz), data[1] = amplitude (rad),
  then dims ``muscle`` (2) x ``paper_coefficient`` (2K + 1): [A0, A1..AK, B1..BK] per muscle.
- ``tracking_cost``: dim ``J1,J2,J`` (3): effort, tracking and total cost over the last cycles.

An empty layout (``dim == []``) is accepted where the data length alone is unambiguous,
so a hand-typed ``ros2 topic pub`` works; a layout that is present must match.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from typing import Protocol

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from finger_tap.errors import InputError
from finger_tap.model.excitation import MUSCLES, CoefficientError, Excitation

#: Name of the one joint in ``joint_states`` and ``desired_joint_states``.
JOINT = "mcp"
#: Columns of ``muscle_states``.
MUSCLE_STATE_FIELDS = ("excitation", "activation", "fiber_length", "fiber_velocity", "tendon_force")
#: Entries of ``tracking_cost``.
COST_FIELDS = ("J1", "J2", "J")
#: Header entries (data_offset) of ``excitation_coefficients``: frequency (Hz), amplitude (rad).
COEFFICIENT_HEADER = 2
#: The two values of a serialized ``muscle_excitation``, its last 16 bytes (CDR little endian).
_TWO_DOUBLES = struct.Struct("<2d")


class MessageError(InputError):
    """An incoming message is malformed or out of range; the message says why."""


class _Logger(Protocol):
    def warning(self, message: str, **kwargs: object) -> bool: ...


class Rejections:
    """Counts rejected messages per topic and logs at most one warning per ``throttle`` seconds."""

    def __init__(self, logger: _Logger, throttle: float = 1.0):
        self._logger = logger
        self._throttle = throttle
        self.counts: dict[str, int] = {}

    def reject(self, topic: str, error: Exception) -> None:
        """Count one rejected message on ``topic`` and warn (throttled) with the reason."""
        self.counts[topic] = self.counts.get(topic, 0) + 1
        self._logger.warning(
            f"rejected message on '{topic}' ({self.counts[topic]} so far): {error}",
            throttle_duration_sec=self._throttle,
        )

    @property
    def total(self) -> int:
        """Messages rejected on all topics."""
        return sum(self.counts.values())

    def summary(self) -> str:
        """One line: ``rejected N messages (topic: n, ...)``."""
        detail = ", ".join(f"{t}: {n}" for t, n in sorted(self.counts.items()))
        return f"rejected {self.total} messages" + (f" ({detail})" if detail else "")


def _dims(*spec: tuple[str, int]) -> list[MultiArrayDimension]:
    """Row-major dimensions from (label, size) pairs."""
    sizes = [size for _, size in spec]
    return [
        MultiArrayDimension(label=label, size=size, stride=int(np.prod(sizes[i:])))
        for i, (label, size) in enumerate(spec)
    ]


def _check_shape(msg: Float64MultiArray, spec: Sequence[tuple[str, int]], offset: int = 0,
                 optional_layout: bool = True) -> None:
    """Check the layout of ``msg`` against ``spec`` (and ``offset``) and its data length."""
    dims = msg.layout.dim
    if (dims or not optional_layout) and (
            len(dims) != len(spec) or msg.layout.data_offset != offset
            or any(d.label != label or d.size != size for d, (label, size) in zip(dims, spec, strict=False))):
        got = [(d.label, d.size) for d in dims]
        raise MessageError(f"layout {got} offset {msg.layout.data_offset}, expected {list(spec)} offset {offset}")
    size = offset + math.prod(s for _, s in spec)
    if len(msg.data) != size:
        raise MessageError(f"{len(msg.data)} values, expected {size}")


def _check_array(msg: Float64MultiArray, spec: Sequence[tuple[str, int]], offset: int = 0,
                 optional_layout: bool = True) -> np.ndarray:
    """The data of ``msg`` after the offset, checked against the layout and for finiteness."""
    _check_shape(msg, spec, offset, optional_layout)
    data = np.asarray(msg.data, dtype=float)
    if not np.all(np.isfinite(data)):
        raise MessageError(f"non-finite value in {data.tolist()}")
    return data


def _array_message(spec: Sequence[tuple[str, int]], offset: int = 0) -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.layout.dim = _dims(*spec)
    msg.layout.data_offset = offset
    msg.data = [0.0] * (offset + int(np.prod([s for _, s in spec])))
    return msg


EXCITATION_LAYOUT = (("muscle", len(MUSCLES)),)
MUSCLE_STATES_LAYOUT = (("muscle", len(MUSCLES)), (",".join(MUSCLE_STATE_FIELDS), len(MUSCLE_STATE_FIELDS)))
COST_LAYOUT = ((",".join(COST_FIELDS), len(COST_FIELDS)),)


def excitation_message() -> Float64MultiArray:
    """A ``muscle_excitation`` message to fill in place: ``msg.data[0], msg.data[1] = u_f, u_e``."""
    return _array_message(EXCITATION_LAYOUT)


def decode_excitation(msg: Float64MultiArray) -> tuple[float, float]:
    """(u_flexor, u_extensor) of a ``muscle_excitation`` message, each checked to be in [0, 1]."""
    _check_shape(msg, EXCITATION_LAYOUT)  # in plain Python: this runs for every sample of a 1 kHz stream
    u_f, u_e = msg.data
    if not (0.0 <= u_f <= 1.0 and 0.0 <= u_e <= 1.0):
        finite = math.isfinite(u_f) and math.isfinite(u_e)
        raise MessageError(f"{'excitation' if finite else 'non-finite value in'} [{u_f!r}, {u_e!r}]"
                           + (" outside [0, 1]" if finite else ""))
    return float(u_f), float(u_e)


class ExcitationStream:
    """``muscle_excitation`` samples as serialized (CDR) messages, many at a time, for 1 kHz streams.

    Publishing serialized bytes skips rclpy's per-message conversion (measured 17 vs 9 us
    per message), and taking them serialized skips the conversion back (13 vs 2 us). A
    message is this node's own layout (``dim`` ``muscle`` (2)) followed by the two values,
    so encoding a batch is one array operation and decoding one is a byte comparison and an
    unpack per message; any other message (an empty layout from a hand-typed
    ``ros2 topic pub``, a malformed one) is deserialized and checked by
    :func:`decode_excitation`, which also gives the reason for a rejection.
    """

    def __init__(self) -> None:
        template = serialize_message(excitation_message())
        if template[:2] != b"\x00\x01":  # CDR little endian: the values are the last 16 bytes as '<f8'
            raise RuntimeError(f"unexpected CDR encapsulation {template[:4]!r}")
        self._prefix = template[:-16]
        self._header = np.frombuffer(self._prefix, dtype=np.uint8)
        self.size = len(template)  #: bytes per message

    def encode(self, u: np.ndarray) -> list[bytes]:
        """Serialized messages of the (n, 2) excitations ``u`` (flexor, extensor)."""
        u = np.asarray(u, dtype="<f8").reshape(-1, 2)
        buffer = np.empty((u.shape[0], self.size), dtype=np.uint8)
        buffer[:, : -16] = self._header
        buffer[:, -16:] = u.view(np.uint8).reshape(-1, 16)
        blob = buffer.tobytes()
        return [blob[i : i + self.size] for i in range(0, len(blob), self.size)]

    def decode(self, raw: Sequence[bytes]) -> tuple[list[tuple[float, float]], list[MessageError]]:
        """The valid (u_flexor, u_extensor) of ``raw`` in order, and why each of the others was rejected."""
        values: list[tuple[float, float]] = []
        errors: list[MessageError] = []
        for data in raw:  # plain Python: about 1 us a message, a wake-up usually brings one to a few hundred
            if len(data) == self.size and data.startswith(self._prefix):
                u_f, u_e = _TWO_DOUBLES.unpack_from(data, self.size - 16)
                if 0.0 <= u_f <= 1.0 and 0.0 <= u_e <= 1.0:  # NaN fails too
                    values.append((u_f, u_e))
                    continue
            try:
                values.append(decode_excitation(deserialize_message(data, Float64MultiArray)))
            except MessageError as exc:
                errors.append(exc)
            except Exception as exc:  # not even a Float64MultiArray: the CDR does not parse
                errors.append(MessageError(f"undecodable message ({exc})"))
        return values, errors


def muscle_states_message() -> Float64MultiArray:
    """A ``muscle_states`` message to fill in place (row-major muscle x field)."""
    return _array_message(MUSCLE_STATES_LAYOUT)


def decode_muscle_states(msg: Float64MultiArray) -> np.ndarray:
    """(2, 5) array muscle x :data:`MUSCLE_STATE_FIELDS` of a ``muscle_states`` message."""
    return _check_array(msg, MUSCLE_STATES_LAYOUT).reshape(len(MUSCLES), len(MUSCLE_STATE_FIELDS))


def cost_message(j1: float, j2: float, j: float) -> Float64MultiArray:
    """A ``tracking_cost`` message (J1, J2, J)."""
    msg = _array_message(COST_LAYOUT)
    msg.data = [float(j1), float(j2), float(j)]
    return msg


def decode_cost(msg: Float64MultiArray) -> tuple[float, float, float]:
    """(J1, J2, J) of a ``tracking_cost`` message."""
    j1, j2, j = _check_array(msg, COST_LAYOUT)
    return float(j1), float(j2), float(j)


def coefficients_message(excitation: Excitation, amplitude: float) -> Float64MultiArray:
    """An ``excitation_coefficients`` message for ``excitation`` (paper form) made for ``amplitude`` rad."""
    n = excitation.flexor.size
    msg = _array_message((("muscle", len(MUSCLES)), ("paper_coefficient", n)), COEFFICIENT_HEADER)
    msg.data = [float(excitation.frequency), float(amplitude),
                *(float(v) for v in np.concatenate([excitation.flexor, excitation.extensor]))]
    return msg


def decode_coefficients(msg: Float64MultiArray, order: int) -> Excitation:
    """Validated :class:`Excitation` (frequency and amplitude set) of an ``excitation_coefficients`` message."""
    n = 2 * order + 1
    data = _check_array(msg, (("muscle", len(MUSCLES)), ("paper_coefficient", n)), COEFFICIENT_HEADER,
                        optional_layout=False)
    frequency, amplitude = float(data[0]), float(data[1])
    if not 0.0 < amplitude <= math.pi / 2:
        raise MessageError(f"amplitude {amplitude!r} rad outside (0, pi/2]")
    coefficients = data[COEFFICIENT_HEADER:].reshape(len(MUSCLES), n)
    try:
        return Excitation(frequency, coefficients[0], coefficients[1], amplitude).validated(order, "message")
    except CoefficientError as exc:
        raise MessageError(str(exc)) from None


def joint_state_message() -> JointState:
    """A one-joint (``mcp``) JointState to fill in place: position, velocity and effort have one entry each."""
    msg = JointState()
    msg.name = [JOINT]
    msg.position = [0.0]
    msg.velocity = [0.0]
    msg.effort = [0.0]
    return msg


def set_stamp(msg: JointState, nanoseconds: int) -> None:
    """Set ``msg.header.stamp`` to a time in integer nanoseconds."""
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(nanoseconds), 1_000_000_000)


def stamp_ns(msg: JointState) -> int:
    """The header stamp of ``msg`` in integer nanoseconds."""
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def decode_joint_state(msg: JointState) -> tuple[int, float, float]:
    """(stamp ns, position rad, velocity rad/s) of a one-joint ``mcp`` JointState."""
    if list(msg.name) != [JOINT] or len(msg.position) != 1 or len(msg.velocity) != 1:
        raise MessageError(f"expected joint ['{JOINT}'] with one position and velocity, got {list(msg.name)}")
    position, velocity = float(msg.position[0]), float(msg.velocity[0])
    if not (math.isfinite(position) and math.isfinite(velocity)):
        raise MessageError(f"non-finite position {position!r} or velocity {velocity!r}")
    return stamp_ns(msg), position, velocity


class StampOrder:
    """Rejects a stamp earlier than the last accepted one on the same topic (MessageError)."""

    def __init__(self) -> None:
        self._last: int | None = None

    def check(self, stamp: int) -> None:
        """Accept ``stamp`` (ns) or raise :class:`MessageError` if it goes backwards."""
        if self._last is not None and stamp < self._last:
            raise MessageError(f"stamp {stamp * 1e-9:.6f} s went backwards (last {self._last * 1e-9:.6f} s)")
        self._last = stamp

    def reset(self) -> None:
        """Forget the last stamp (after the publisher restarted its time)."""
        self._last = None
