"""Codecs of finger_tap's topics (layouts in :mod:`finger_tap.contract`), and the one mechanism that rejects bad
messages.

Every node builds its outgoing messages from the templates here and decodes incoming ones
with the ``decode_*`` functions, which treat every field as untrusted and raise
:class:`MessageError` naming what is wrong (never an IndexError, never a NaN passed on);
:class:`Rejections` counts those and logs a throttled warning, so bad input is never fatal.
An empty layout (``dim == []``) is accepted where the data length alone is unambiguous, so a
hand-typed ``ros2 topic pub`` works; a layout that is present must match.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple, Protocol

import numpy as np
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from finger_tap.contract import (
    BOUNDARY_HEADER,
    COEFFICIENT_HEADER,
    COST_FIELDS,
    JOINT,
    MAX_EXTERNAL_TORQUE,
    MUSCLE_STATE_FIELDS,
    MUSCLES,
    REPLAN_FIELDS,
    SCHEDULE_HEADER,
    START_HEADER,
)
from finger_tap.errors import InputError
from finger_tap.loop.playback import Playback
from finger_tap.loop.stepper import Command
from finger_tap.model import CoefficientError, Excitation, State
from finger_tap.ros.fixed_layout import FixedLayout
from finger_tap.ros.graph import publisher_gid

#: Largest array this package decodes (a coefficient set of order 50 with every header); longer is rejected.
MAX_VALUES = 2 + len(START_HEADER) + len(BOUNDARY_HEADER) + len(SCHEDULE_HEADER) + 2 * 101
NS = 1_000_000_000


class MessageError(InputError):
    """An incoming message is malformed or out of range; the message says why."""


class _Logger(Protocol):
    def warning(self, message: str, **kwargs: object) -> bool: ...


class Rejections:
    """Counts rejected messages per topic and logs at most one warning per topic per ``throttle`` seconds.

    The throttle is checked here, before anything is formatted: rclpy's own ``throttle_duration_sec``
    costs about 0.5 ms a call (it inspects the caller's frame), which under a 5 kHz flood of bad
    messages took the simulator's whole core.
    """

    def __init__(self, logger: _Logger, throttle: float = 1.0, clock: Callable[[], float] = time.monotonic):
        self._logger = logger
        self._throttle = throttle
        self._clock = clock  #: s, monotonic
        self._next_warning: dict[str, float] = {}  #: per topic, the clock time the next warning may come
        self.counts: dict[str, int] = {}

    def reject(self, topic: str, error: Exception) -> None:
        """Count one rejected message on ``topic`` and warn (throttled) with the reason."""
        count = self.counts[topic] = self.counts.get(topic, 0) + 1
        now = self._clock()
        if now >= self._next_warning.get(topic, -math.inf):
            self._next_warning[topic] = now + self._throttle
            self._logger.warning(f"rejected message on '{topic}' ({count} so far): {error}")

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


def _check_shape(msg: Float64MultiArray, spec: Sequence[tuple[str, int]]) -> None:
    """Check the layout of ``msg`` (if it has one) against ``spec``, and its data length."""
    dims = msg.layout.dim
    if dims and (len(dims) != len(spec) or msg.layout.data_offset != 0
                 or any(d.label != label or d.size != size for d, (label, size) in zip(dims, spec, strict=False))):
        got = [(d.label, d.size) for d in dims[:4]]
        raise MessageError(f"layout {got} offset {msg.layout.data_offset}, expected {list(spec)} offset 0")
    size = math.prod(s for _, s in spec)
    if len(msg.data) != size:
        raise MessageError(f"{len(msg.data)} values, expected {size}")


def _check_array(msg: Float64MultiArray, spec: Sequence[tuple[str, int]]) -> np.ndarray:
    """The data of ``msg``, checked against the layout and for finiteness."""
    _check_shape(msg, spec)
    data = np.asarray(msg.data, dtype=float)
    if not np.all(np.isfinite(data)):
        raise MessageError("non-finite value in the data")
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
REPLAN_LAYOUT = ((",".join(REPLAN_FIELDS), len(REPLAN_FIELDS)),)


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

    The node's own layout (``dim`` ``muscle`` (2)) is encoded and decoded at fixed offsets
    (:class:`~finger_tap.ros.fixed_layout.FixedLayout`); any other message (an empty layout
    from a hand-typed ``ros2 topic pub``, a malformed one) is deserialized and checked by
    :func:`decode_excitation`, which also gives the reason for a rejection. A message far
    larger than a command is rejected without deserializing it.

    Every message taken, valid or not, is tallied by its publisher (GID) and publication sequence
    number, so :attr:`never_arrived` says how many a publisher sent between its first and last
    message seen that this reader never got (dropped in transport, or by a full reader history
    under a flood), and :attr:`before_first_seen` how many it sent before the first one this reader
    got (a publisher's sequence starts at 1; a volatile reader takes nothing from before it matched
    the publisher, and the publisher may match it first): a rejection count then adds up to what
    was published.
    """

    #: Publishers tallied at most (a bound on the memory many short-lived publishers could take); others pass
    #: untallied.
    MAX_PUBLISHERS = 64

    def __init__(self) -> None:
        self.layout = FixedLayout(excitation_message(), [("data[0]", "<d"), ("data[1]", "<d")])
        self.size = self.layout.size  #: bytes per message
        self._tally: dict[bytes, list[int]] = {}  #: per publisher GID: first and last sequence number, messages

    @property
    def never_arrived(self) -> int:
        """Messages missing from the sequence numbers of every tallied publisher, between its first and last."""
        return sum(max(0, last - first + 1 - taken) for first, last, taken in self._tally.values())

    @property
    def before_first_seen(self) -> int:
        """Messages every tallied publisher sent before the first this reader got (its sequence starts at 1)."""
        return sum(first - 1 for first, _last, _taken in self._tally.values())

    def _count(self, info: dict, sequence: object) -> None:
        """Tally one message of the publisher of ``info``."""
        if not isinstance(sequence, int) or sequence < 1:
            return
        gid = publisher_gid(info)
        tally = self._tally.get(gid)
        if tally is None:
            if len(self._tally) < self.MAX_PUBLISHERS:
                self._tally[gid] = [sequence, sequence, 1]
            return
        tally[0], tally[1], tally[2] = min(tally[0], sequence), max(tally[1], sequence), tally[2] + 1

    def encode(self, u: np.ndarray) -> list[bytes]:
        """Serialized messages of the (n, 2) excitations ``u`` (flexor, extensor)."""
        return self.layout.encode(np.asarray(u, dtype=float).reshape(-1, 2))

    def decode(self, raw: Sequence[tuple[bytes, dict]], source_of: Callable[[dict], str]
               ) -> tuple[list[Command], list[MessageError]]:
        """The valid commands of ``raw`` ((serialized message, MessageInfo) pairs) in order, and why each of the
        others was rejected; ``source_of(info)`` names the publishing node."""
        commands: list[Command] = []
        errors: list[MessageError] = []
        for data, info in raw:  # plain Python: about 1 us a message; a wake-up brings one to a few hundred
            sequence = info.get("publication_sequence_number")
            self._count(info, sequence)
            try:
                u = self._values(data)
            except MessageError as exc:
                # without its traceback: that holds this frame, whose `errors` holds the error, a cycle that
                # kept every message of the batch (80 kB each in a flood of huge arrays) until a full collection
                errors.append(exc.with_traceback(None))
                continue
            if not isinstance(sequence, int) or sequence < 1:
                errors.append(MessageError("no publication sequence number from the middleware"))
                continue
            commands.append(Command(source_of(info), sequence, u))
        return commands, errors

    def _values(self, data: bytes) -> tuple[float, float]:
        """(u_flexor, u_extensor) of one serialized message; the usual layout without deserializing it."""
        fast = self.layout.values(data)
        if fast is not None:
            u_f, u_e = fast
            if 0.0 <= u_f <= 1.0 and 0.0 <= u_e <= 1.0:  # NaN fails too
                return u_f, u_e
            raise MessageError(f"excitation [{u_f!r}, {u_e!r}] outside [0, 1]")
        if len(data) > self.size + 64:  # room for a hand-typed layout, not for a flood of large arrays
            raise MessageError(f"{len(data)} bytes, far more than a muscle_excitation ({self.size} bytes)")
        return _slow(data, Float64MultiArray, decode_excitation)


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


def replan_message(wall_time: float, J: float, previous_J: float, boundary_time: float, published: int,
                   dropped: int, kept: int) -> Float64MultiArray:
    """A ``replan_stats`` message (:data:`~finger_tap.contract.REPLAN_FIELDS`)."""
    msg = _array_message(REPLAN_LAYOUT)
    msg.data = [float(wall_time), float(J), float(previous_J), float(boundary_time), float(published),
                float(dropped), float(kept)]
    return msg


def decode_replan(msg: Float64MultiArray) -> dict[str, float]:
    """``{field: value}`` of a ``replan_stats`` message."""
    return dict(zip(REPLAN_FIELDS, (float(v) for v in _check_array(msg, REPLAN_LAYOUT)), strict=True))


class CoefficientSet(NamedTuple):
    """A decoded ``excitation_coefficients`` message."""

    excitation: Excitation  #: the set, frequency and amplitude set
    start: State | None  #: the state at its phase 0 (a periodic optimum), or None: the task's start
    boundary_ns: int | None  #: the boundary it was made for (ns, the generator's clock), or None: the next one


def _coefficient_payload(excitation: Excitation, start: State | None,
                         boundary_ns: int | None = None) -> tuple[list[float], int]:
    """(header + coefficients, header length) of a set (amplitude set), its optional start state and boundary."""
    header = [float(excitation.frequency), float(excitation.amplitude)]
    if start is not None:
        header += [float(v) for v in start.array]
    if boundary_ns is not None:
        if boundary_ns < 0:
            raise ValueError(f"boundary {boundary_ns} ns before the clock's origin")
        header += [float(v) for v in divmod(int(boundary_ns), NS)]
    return header + [float(v) for v in np.concatenate([excitation.flexor, excitation.extensor])], len(header)


def coefficients_message(excitation: Excitation, start: State | None = None,
                         boundary_ns: int | None = None) -> Float64MultiArray:
    """An ``excitation_coefficients`` message: a set (paper form, amplitude set), optionally its start state and
    the period boundary (ns, the generator's clock) it was made for."""
    if excitation.amplitude is None:
        raise ValueError("a coefficient set on the wire names its amplitude")
    data, offset = _coefficient_payload(excitation, start, boundary_ns)
    msg = _array_message((("muscle", len(MUSCLES)), ("paper_coefficient", excitation.flexor.size)), offset)
    msg.data = data
    return msg


def _decode_payload(data: np.ndarray, dims: Sequence, order: int | None, *,
                    boundary: bool = True) -> CoefficientSet:
    """The set (start state, boundary) of a coefficient payload: header values then muscle x paper_coefficient.

    ``boundary`` False: a payload that cannot carry one (the schedule's)."""
    n = int(dims[-1].size) if dims else None
    header, start_size, boundary_size = len(COEFFICIENT_HEADER), len(START_HEADER), len(BOUNDARY_HEADER)
    if n is None:  # no layout: the length must say which header it has
        options = [h for h in (header, header + start_size) if (data.size - h) % 2 == 0
                   and (data.size - h) // 2 % 2 == 1 and (data.size - h) >= 6]
        if len(options) != 1:
            raise MessageError(f"{data.size} values: not a coefficient set (give the layout)")
        offset = options[0]
    else:
        offset = data.size - 2 * n
    forms = {header: "(frequency, amplitude)", header + start_size: "(with the start state)"}
    if boundary:
        forms |= {header + boundary_size: "(with the boundary)",
                  header + start_size + boundary_size: "(with the start state and the boundary)"}
    if offset not in forms:
        raise MessageError(f"header of {offset} values, expected " + ", ".join(f"{k} {v}" for k, v in forms.items()))
    frequency, amplitude = float(data[0]), float(data[1])
    if not 0.0 < amplitude <= math.pi / 2:
        raise MessageError(f"amplitude {amplitude!r} rad outside (0, pi/2]")
    has_boundary = offset - header in (boundary_size, start_size + boundary_size)
    start_end = offset - boundary_size if has_boundary else offset
    start = State(data[header:start_end]) if start_end > header else None
    boundary_ns = None
    if has_boundary:
        sec, nanosec = data[start_end:offset]
        if sec != round(sec) or nanosec != round(nanosec) or sec < 0 or not 0 <= nanosec < NS or sec >= 2 ** 31:
            raise MessageError(f"boundary ({float(sec)!r} s, {float(nanosec)!r} ns) must be whole s in [0, 2^31) "
                               "and whole ns in [0, 1e9)")
        boundary_ns = int(sec) * NS + int(nanosec)
    coefficients = data[offset:].reshape(len(MUSCLES), -1)
    try:
        excitation = Excitation(frequency, coefficients[0], coefficients[1], amplitude).validated(order, "message")
    except CoefficientError as exc:
        raise MessageError(str(exc)) from None
    return CoefficientSet(excitation, start, boundary_ns)


def _array_data(msg: Float64MultiArray) -> np.ndarray:
    """The data of an array message, bounded in size and finite."""
    if len(msg.data) > MAX_VALUES:
        raise MessageError(f"{len(msg.data)} values, more than the {MAX_VALUES} of any finger_tap message")
    data = np.asarray(msg.data, dtype=float)
    if not np.all(np.isfinite(data)):
        raise MessageError("non-finite value in the data")
    return data


def decode_coefficients(msg: Float64MultiArray, order: int | None = None) -> CoefficientSet:
    """The validated set (frequency and amplitude set), optional start state and boundary of
    ``excitation_coefficients``.

    ``order`` (the task's Fourier order) is required of the set when given.
    """
    data = _array_data(msg)
    dims = list(msg.layout.dim)
    if dims:
        if len(dims) != 2 or (dims[0].label, dims[0].size) != ("muscle", len(MUSCLES)) \
                or dims[1].label != "paper_coefficient" or msg.layout.data_offset + 2 * dims[1].size != data.size:
            raise MessageError(f"layout {[(d.label, d.size) for d in dims]} offset {msg.layout.data_offset} does not "
                               f"fit {data.size} values of muscle x paper_coefficient after a header")
    return _decode_payload(data, dims, order)


def schedule_message(playback: Playback) -> Float64MultiArray:
    """An ``excitation_schedule`` message for a schedule entry."""
    grid_sec, grid_ns = divmod(playback.grid_origin_ns, NS)
    set_sec, set_ns = divmod(playback.set_origin_ns, NS)
    payload, offset = _coefficient_payload(playback.excitation, playback.start)
    header = [float(grid_sec), float(grid_ns), float(playback.sample_period_ns), float(playback.first_sequence),
              float(set_sec), float(set_ns)]
    msg = _array_message((("muscle", len(MUSCLES)), ("paper_coefficient", playback.excitation.flexor.size)),
                         len(header) + offset)
    msg.data = header + payload
    return msg


def decode_schedule(msg: Float64MultiArray, source: str = "") -> Playback:
    """The schedule entry of an ``excitation_schedule`` message (``source``: the node that sent it)."""
    data = _array_data(msg)
    dims = list(msg.layout.dim)
    h = len(SCHEDULE_HEADER)
    if len(dims) != 2 or dims[1].label != "paper_coefficient" or msg.layout.data_offset + 2 * dims[1].size \
            != data.size or msg.layout.data_offset < h:
        raise MessageError("not an excitation_schedule layout (header, then muscle x paper_coefficient)")
    head = data[:h]
    if np.any(head != np.round(head)) or np.any(head < 0) or head[2] < 1 or head[3] < 1 \
            or head[1] >= NS or head[5] >= NS:
        raise MessageError(f"schedule header {head.tolist()} is not whole non-negative times and counts")
    sec, ns, period, first, set_sec, set_ns = (int(v) for v in head)
    excitation, start, _ = _decode_payload(data[h:], dims, None, boundary=False)
    return Playback(excitation, set_sec * NS + set_ns, sec * NS + ns, period, first, start, source)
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
    """(stamp ns, position rad, velocity rad/s) of a one-joint ``mcp`` JointState; every field checked."""
    names, position, velocity = list(msg.name), list(msg.position), list(msg.velocity)
    if names != [JOINT] or len(position) != 1 or len(velocity) != 1:
        raise MessageError(f"expected joint ['{JOINT}'] with one position and one velocity, got names "
                           f"{names[:3]}{'...' if len(names) > 3 else ''}, {len(position)} positions, "
                           f"{len(velocity)} velocities")
    if not (math.isfinite(position[0]) and math.isfinite(velocity[0])):
        raise MessageError(f"non-finite position {position[0]!r} or velocity {velocity[0]!r}")
    if not 0 <= msg.header.stamp.nanosec < NS:
        raise MessageError(f"stamp nanosec {msg.header.stamp.nanosec} outside [0, 1e9)")
    return stamp_ns(msg), float(position[0]), float(velocity[0])


def torque_message(torque: float, stamp_ns: int = 0) -> JointState:
    """An ``external_torque`` message: joint ``mcp``, effort = torque (N m, flexion positive) from ``stamp_ns``."""
    msg = JointState()
    msg.name = [JOINT]
    msg.effort = [float(torque)]
    set_stamp(msg, stamp_ns)
    return msg


def decode_torque(msg: JointState) -> tuple[int, float]:
    """(stamp ns, torque N m) of an ``external_torque`` message: joint ``mcp``, one effort, finite and at most
    :data:`~finger_tap.contract.MAX_EXTERNAL_TORQUE` in size; positions and velocities, if any, are ignored."""
    names, effort = list(msg.name), list(msg.effort)
    if names != [JOINT] or len(effort) != 1:
        raise MessageError(f"expected joint ['{JOINT}'] with one effort, got names {names[:3]}"
                           f"{'...' if len(names) > 3 else ''}, {len(effort)} efforts")
    torque = effort[0]
    if not (math.isfinite(torque) and abs(torque) <= MAX_EXTERNAL_TORQUE):
        raise MessageError(f"external torque (effort) must be a finite number in [-{MAX_EXTERNAL_TORQUE:g}, "
                           f"{MAX_EXTERNAL_TORQUE:g}] N m, got {torque!r}")
    if not 0 <= msg.header.stamp.nanosec < NS or msg.header.stamp.sec < 0:
        raise MessageError(f"stamp {msg.header.stamp.sec} s {msg.header.stamp.nanosec} ns is not a time")
    return stamp_ns(msg), float(torque)


def _float64_array_parses(data: bytes) -> bool:
    """Whether ``data`` is a whole CDR-serialized Float64MultiArray (either byte order): the walk the C
    deserializer makes, in Python, bounds checked. Asked first, so bytes that are no message are rejected
    without the C deserializer, which prints a line to stderr for every buffer it cannot parse."""
    if len(data) < 4 or data[:2] not in (b"\x00\x00", b"\x00\x01"):
        return False
    order = "<" if data[1] == 1 else ">"
    body, pos = memoryview(data)[4:], 0

    def uint32() -> int:
        nonlocal pos
        pos += -pos % 4
        if pos + 4 > len(body):
            raise IndexError
        pos += 4
        return struct.unpack_from(order + "I", body, pos - 4)[0]

    try:
        dims = uint32()
        if 12 * dims > len(body):  # each dimension takes at least 12 bytes
            return False
        for _ in range(dims):
            length = uint32()  # read first: `pos += uint32()` would add the length to pos from before its prefix
            pos += length  # the label, with its NUL
            uint32(), uint32()  # size, stride
        uint32()  # data_offset
        count = uint32()
    except IndexError:
        return False
    if count:  # the doubles are 8-aligned; an empty sequence needs no padding (Fast CDR reads 16 bytes as whole)
        pos += -pos % 8
    return pos + 8 * count <= len(body)


def _slow(data: bytes, cls: type, decode: Callable[[Any], Any]) -> Any:
    """Deserialize a message that is not in a fixed layout and check it with ``decode``; MessageError if it is no
    ``cls`` at all."""
    if cls is Float64MultiArray and not _float64_array_parses(data):
        raise MessageError(f"undecodable {cls.__name__} ({len(data)} bytes that are no CDR {cls.__name__})")
    try:
        message = deserialize_message(data, cls)
    except Exception as exc:  # not even this type: the CDR does not parse
        raise MessageError(f"undecodable {cls.__name__} ({exc})") from None
    return decode(message)


class JointStream:
    """``joint_states`` / ``desired_joint_states`` as serialized messages: batches encoded at fixed offsets,
    each message decoded with every field checked (:func:`decode_joint_state`'s rules)."""

    FIELDS = (("header.stamp.sec", "<i"), ("header.stamp.nanosec", "<I"), ("position[0]", "<d"),
              ("velocity[0]", "<d"), ("effort[0]", "<d"))

    def __init__(self) -> None:
        self.layout = FixedLayout(joint_state_message(), self.FIELDS)

    def encode(self, stamps_ns: Sequence[int], position: Sequence[float], velocity: Sequence[float],
               effort: Sequence[float]) -> list[bytes]:
        """Serialized one-joint messages; stamps in integer ns."""
        sec, nanosec = np.divmod(np.asarray(stamps_ns, dtype=np.int64), NS)
        return self.layout.encode(np.column_stack([sec, nanosec, position, velocity, effort]).astype(object))

    def decode(self, data: bytes) -> tuple[int, float, float]:
        """(stamp ns, position rad, velocity rad/s) of a serialized JointState, or MessageError."""
        fast = self.layout.values(data)
        if fast is None:
            return _slow(data, JointState, decode_joint_state)
        sec, nanosec, position, velocity, _ = fast
        if not (math.isfinite(position) and math.isfinite(velocity)):
            raise MessageError(f"non-finite position {position!r} or velocity {velocity!r}")
        if nanosec >= NS:
            raise MessageError(f"stamp nanosec {nanosec} outside [0, 1e9)")
        return sec * NS + nanosec, position, velocity


class MuscleStream:
    """``muscle_states`` as serialized messages: the node's layout at fixed offsets, others checked in full."""

    def __init__(self) -> None:
        self.layout = FixedLayout(muscle_states_message(),
                                  [(f"data[{k}]", "<d") for k in range(len(MUSCLES) * len(MUSCLE_STATE_FIELDS))])

    def encode(self, rows: np.ndarray) -> list[bytes]:
        """Serialized messages of (n, 10) rows, muscle-major as :func:`muscle_states_message`."""
        return self.layout.encode(np.asarray(rows, dtype=float))

    def decode(self, data: bytes) -> np.ndarray:
        """(2, 5) muscle x field of a serialized message, or MessageError."""
        fast = self.layout.values(data)
        if fast is None:
            return _slow(data, Float64MultiArray, decode_muscle_states)
        values = np.array(fast)
        if not np.all(np.isfinite(values)):
            raise MessageError("non-finite value in the data")
        return values.reshape(len(MUSCLES), len(MUSCLE_STATE_FIELDS))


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
