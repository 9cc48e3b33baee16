"""Message codecs and the shared rejection counter (no processes)."""

from __future__ import annotations

import gc
import math
import re

import numpy as np
import pytest
import rclpy.logging
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64MultiArray

from finger_tap.loop.playback import Playback
from finger_tap.loop.stepper import Command
from finger_tap.model import Excitation, State, load_coefficients
from finger_tap.ros.messages import (
    ExcitationStream,
    MessageError,
    Rejections,
    StampOrder,
    _dims,
    _float64_array_parses,
    coefficients_message,
    cost_message,
    decode_coefficients,
    decode_cost,
    decode_excitation,
    decode_joint_state,
    decode_muscle_states,
    decode_schedule,
    decode_torque,
    excitation_message,
    joint_state_message,
    muscle_states_message,
    schedule_message,
    set_stamp,
    torque_message,
)

COEFFICIENTS = "config/coefficients_6hz.yaml"


def test_excitation_round_trip_and_layout():
    msg = excitation_message()
    assert [(d.label, d.size) for d in msg.layout.dim] == [("muscle", 2)]
    msg.data[0], msg.data[1] = 0.25, 1.0
    assert decode_excitation(msg) == (0.25, 1.0)


@pytest.mark.parametrize("data, reason", [
    ([0.1], "1 values"), ([0.1, 0.2, 0.3], "3 values"), ([math.nan, 0.2], "non-finite"),
    ([0.1, 1.5], "outside"), ([-0.01, 0.2], "outside"),
])
def test_bad_excitation_is_rejected_with_a_reason(data, reason):
    msg = Float64MultiArray()
    msg.data = data
    with pytest.raises(MessageError, match=reason):
        decode_excitation(msg)


def test_wrong_layout_is_rejected():
    msg = excitation_message()
    msg.layout.dim[0].label = "joint"
    with pytest.raises(MessageError, match="layout"):
        decode_excitation(msg)


def test_muscle_states_and_cost_round_trip():
    msg = muscle_states_message()
    labels = ["muscle", "excitation,activation,fiber_length,fiber_velocity,tendon_force"]
    assert [d.label for d in msg.layout.dim] == labels
    msg.data = list(np.arange(10.0))
    assert decode_muscle_states(msg)[1, 1] == 6.0
    assert decode_cost(cost_message(1.0, 2.0, 3.0)) == (1.0, 2.0, 3.0)


def test_coefficients_round_trip_carries_frequency_amplitude_and_the_start_state():
    exc = load_coefficients(COEFFICIENTS)
    msg = coefficients_message(exc)
    assert msg.layout.data_offset == 2 and len(msg.data) == 32
    back, start, boundary = decode_coefficients(msg, 7)
    assert back.frequency == exc.frequency and back.amplitude == 0.31 and start is None and boundary is None
    np.testing.assert_array_equal(back.extensor, exc.extensor)
    state = State.of(0.01, 11.0, (0.02, 0.3), (0.17, 0.18))
    with_start = coefficients_message(exc, state)
    assert with_start.layout.data_offset == 8
    back, start, _ = decode_coefficients(with_start, 7)
    np.testing.assert_array_equal(start.array, state.array)
    msg.data[2] = 5.0  # A0 = 5: u far above 1
    with pytest.raises(MessageError, match=r"\[0, 1\]"):
        decode_coefficients(msg, 7)


def test_coefficients_typed_without_a_layout_are_told_apart_by_their_length():
    """`ros2 topic pub` with an empty layout: 2 + 30 values are a set, 2 + 6 + 30 a set with its start state."""
    exc = load_coefficients(COEFFICIENTS)
    state = State.of(0.01, 11.0, (0.02, 0.3), (0.17, 0.18))
    for start in (None, state):
        typed = Float64MultiArray(data=list(coefficients_message(exc, start).data))
        back, back_start, _ = decode_coefficients(typed, 7)
        np.testing.assert_array_equal(back.flexor, exc.flexor)
        assert (back_start is None) == (start is None)
        if start is not None:
            np.testing.assert_array_equal(back_start.array, state.array)
    for size in (33, 31, 10, 6):  # odd, or too short for any order
        with pytest.raises(MessageError, match=f"{size} values: not a coefficient set"):
            decode_coefficients(Float64MultiArray(data=[6.0, 0.31] + [0.1] * (size - 2)))


def test_a_set_made_for_a_boundary_carries_it_to_the_ns_and_a_bad_boundary_is_rejected():
    exc = load_coefficients(COEFFICIENTS)
    state = State.of(0.01, 11.0, (0.02, 0.3), (0.17, 0.18))
    boundary = 1_700_000_008_001_666_667  # 1.7e9 s: whole seconds and nanoseconds beyond float64's ns precision
    for start, offset in ((None, 4), (state, 10)):
        msg = coefficients_message(exc, start, boundary)
        assert msg.layout.data_offset == offset
        back, back_start, back_boundary = decode_coefficients(msg, 7)
        assert back_boundary == boundary and (back_start is None) == (start is None)
        np.testing.assert_array_equal(back.flexor, exc.flexor)
    msg = coefficients_message(exc, None, boundary)
    for sec, nanosec in ((-1.0, 0.0), (3.5, 0.0), (3.0, 1e9), (3.0, -1.0), (2.0 ** 31, 0.0)):
        msg.data[2], msg.data[3] = sec, nanosec
        with pytest.raises(MessageError, match="boundary"):
            decode_coefficients(msg, 7)
    with pytest.raises(ValueError, match="before the clock"):
        coefficients_message(exc, None, -1)


def test_a_schedule_entry_cannot_carry_a_boundary():
    """The schedule says where its set's phase 0 is; a boundary header inside it is not a schedule."""
    exc = load_coefficients(COEFFICIENTS)
    msg = schedule_message(Playback(exc, 5 * 10 ** 9, 10 ** 9, 1_000_000, 1))
    msg.data = [*msg.data[:8], 5.0, 0.0, *msg.data[8:]]
    msg.layout.data_offset += 2
    with pytest.raises(MessageError, match="header of 4 values"):
        decode_schedule(msg)


def test_schedule_round_trip():
    exc = load_coefficients(COEFFICIENTS)
    playback = Playback(exc, 1_700_000_000_123_456_789, 1_700_000_000_000_000_000, 1_000_000, 4321,
                        State.of(0.0, 11.7, (0.05, 0.2), (0.17, 0.18)))
    back = decode_schedule(schedule_message(playback), "/excitation_generator")
    assert (back.set_origin_ns, back.grid_origin_ns, back.sample_period_ns, back.first_sequence) == (
        playback.set_origin_ns, playback.grid_origin_ns, 1_000_000, 4321)
    assert back.source == "/excitation_generator" and back.excitation.frequency == 6.0
    np.testing.assert_array_equal(back.start.array, playback.start.array)
    bad = schedule_message(playback)
    bad.data[3] = 0.5  # a fractional sequence number
    with pytest.raises(MessageError, match="whole"):
        decode_schedule(bad)


def test_joint_state_stamps_and_order():
    msg = joint_state_message()
    set_stamp(msg, 3_000_000_001)
    msg.position[0] = 0.1
    assert decode_joint_state(msg) == (3_000_000_001, 0.1, 0.0)
    order = StampOrder()
    order.check(10)
    order.check(10)
    with pytest.raises(MessageError, match="backwards"):
        order.check(9)


def test_rejections_count_per_topic_and_warn_once_per_topic_per_throttle_period(capfd):
    """What rcutils writes (a real logger, read from the process's stderr), on a clock the test moves."""
    now = [100.0]
    rejections = Rejections(rclpy.logging.get_logger("rejections_test"), throttle=2.0, clock=lambda: now[0])
    for k in range(5):  # at 100.0 (warned), 100.6, 101.2, 101.8, 102.4 (warned: 2 s after the first)
        rejections.reject("muscle_excitation", MessageError(f"bad {k}"))
        now[0] += 0.6
    rejections.reject("joint_states", MessageError("y"))  # another topic: its own throttle
    assert rejections.counts == {"muscle_excitation": 5, "joint_states": 1}
    assert rejections.summary() == "rejected 6 messages (joint_states: 1, muscle_excitation: 5)"
    lines = [line for line in capfd.readouterr().err.splitlines() if "[rejections_test]" in line]
    assert [line.split("]: ")[1] for line in lines] == [
        "rejected message on 'muscle_excitation' (1 so far): bad 0",
        "rejected message on 'muscle_excitation' (5 so far): bad 4",
        "rejected message on 'joint_states' (1 so far): y"], lines
    assert all(line.startswith("[WARN]") for line in lines)


@pytest.mark.parametrize("data", [b"", b"\x00\x01\x00\x00" + bytes(range(40)), b"\x00\x01\x00\x00\xff\xff\xff\x7f",
                                  Float64MultiArray(data=[0.5, 0.5]), Float64MultiArray(data=[0.5] * 3)])
def test_bytes_that_are_no_message_are_rejected_without_the_c_deserializer(capfd, data):
    """It prints a line to stderr for each buffer it cannot parse (5000 lines a second under a flood)."""
    raw = serialize_message(data) if isinstance(data, Float64MultiArray) else data
    stream = ExcitationStream()
    if isinstance(data, Float64MultiArray):  # a whole message with an empty layout: deserialized and checked
        assert _float64_array_parses(raw) and _float64_array_parses(raw[:-8]) is False
        if len(data.data) == 2:
            assert stream._values(raw) == (0.5, 0.5)
        else:
            with pytest.raises(MessageError, match="3 values"):
                stream._values(raw)
    else:
        assert not _float64_array_parses(raw)
        with pytest.raises(MessageError, match="no CDR"):
            stream._values(raw)
    assert "exceeds" not in capfd.readouterr().err


def test_excitation_stream_bytes_are_the_messages_rclpy_serializes():
    stream = ExcitationStream()
    u = np.random.default_rng(0).uniform(0.0, 1.0, (50, 2))
    raw = stream.encode(u)
    # rclpy reads them as the node's own messages (byte for byte only up to CDR padding, which rclpy leaves as is)
    for r, (a, b) in zip(raw, u, strict=True):
        back = deserialize_message(r, Float64MultiArray)
        assert back.data.tolist() == [a, b] and back.layout == excitation_message().layout
    decoded, errors = stream.decode([(r, _info(k + 1)) for k, r in enumerate(raw)], lambda info: "/generator")
    assert errors == [] and np.array_equal([c.u for c in decoded], u)
    assert decoded[3] == Command("/generator", 4, tuple(u[3]))


def test_rejected_messages_are_freed_when_the_batch_is(capfd):
    """The decoded batch, rejections included, holds no reference cycle: its messages go as soon as the caller
    drops it. A rejection kept its traceback, which held the decoding frame and so the whole batch until a full
    garbage collection: under a 5 kHz flood of 80 kB arrays the simulator grew by 470 MB in 12 s (now flat)."""
    stream = ExcitationStream()
    huge = serialize_message(Float64MultiArray(data=[0.5] * 10_000))
    batch = [(huge, _info(k + 1)) for k in range(20)] + [(serialize_message(_excitation(1.5, 0.2)), _info(21))]
    gc.collect()
    gc.disable()
    try:
        decoded, errors = stream.decode(batch, lambda info: "/g")
        assert decoded == [] and len(errors) == 21
        del decoded, errors, batch
        unreachable = gc.collect()  # objects only a cycle kept alive
    finally:
        gc.enable()
    assert unreachable == 0


def _info(sequence: int) -> dict:
    return {"publication_sequence_number": sequence, "publisher_gid": {"data": b"g"}}


def _excitation(u_f: float, u_e: float, layout: bool = True) -> Float64MultiArray:
    msg = excitation_message() if layout else Float64MultiArray()
    msg.data = [float(u_f), float(u_e)]
    return msg


def test_excitation_stream_keeps_order_accepts_hand_typed_and_rejects_with_reasons():
    stream = ExcitationStream()
    raw = [serialize_message(_excitation(0.1, 0.2)),
           serialize_message(_excitation(0.3, 0.4, layout=False)),  # `ros2 topic pub` with an empty layout
           serialize_message(_excitation(1.5, 0.2)),
           serialize_message(_excitation(math.nan, 0.2)),
           b"\x00\x01\x00\x00garbage",
           serialize_message(_excitation(0.5, 0.6)),
           serialize_message(Float64MultiArray(data=[0.5] * 2000))]
    decoded, errors = stream.decode([(r, _info(k + 1)) for k, r in enumerate(raw)], lambda info: "/g")
    np.testing.assert_array_equal([c.u for c in decoded], [[0.1, 0.2], [0.3, 0.4], [0.5, 0.6]])
    assert [c.sequence for c in decoded] == [1, 2, 6]
    assert [type(e) for e in errors] == [MessageError] * 4
    assert "outside [0, 1]" in str(errors[0]) and "outside" in str(errors[1]) and "undecodable" in str(errors[2])
    assert "bytes, far more" in str(errors[3])


def test_joint_and_muscle_streams_round_trip_and_check_every_field():
    from sensor_msgs.msg import JointState

    from finger_tap.ros.messages import JointStream, MuscleStream

    joints = JointStream()
    raw = joints.encode([1_797_454_001_123_456_789, 5], [0.1, 0.2], [1.0, 2.0], [0.01, 0.02])
    back = deserialize_message(raw[0], JointState)
    assert (back.name, list(back.position), list(back.velocity), list(back.effort)) == (["mcp"], [0.1], [1.0], [0.01])
    assert joints.decode(raw[0]) == (1_797_454_001_123_456_789, 0.1, 1.0) and joints.decode(raw[1]) == (5, 0.2, 2.0)
    # the node's layout with a bad value is caught on the fast path; any other layout on the slow one
    with pytest.raises(MessageError, match="non-finite"):
        joints.decode(joints.encode([1], [math.nan], [0.0], [0.0])[0])
    with pytest.raises(MessageError, match="one position"):
        joints.decode(serialize_message(JointState(name=["mcp"], velocity=[0.0])))
    with pytest.raises(MessageError, match="undecodable"):
        joints.decode(b"\x00\x01\x00\x00abc")
    muscles = MuscleStream()
    rows = np.arange(20.0).reshape(2, 10)
    assert np.array_equal(muscles.decode(muscles.encode(rows)[1]), rows[1].reshape(2, 5))
    with pytest.raises(MessageError, match="non-finite"):
        muscles.decode(muscles.encode(np.full((1, 10), math.inf))[0])


def test_external_torque_round_trip_through_cdr():
    from sensor_msgs.msg import JointState

    msg = deserialize_message(serialize_message(torque_message(-0.05, 10 * 10**9 + 5)), JointState)
    assert decode_torque(msg) == (10 * 10**9 + 5, -0.05)
    assert decode_torque(torque_message(0.0)) == (0, 0.0)


@pytest.mark.parametrize(("torque", "reason"), [
    (math.nan, "must be a finite number in [-10, 10] N m, got nan"),
    (math.inf, "got inf"),
    (-11.0, "got -11.0"),
    (1e300, "in [-10, 10] N m"),
])
def test_bad_external_torques_are_rejected_with_the_range(torque, reason):
    with pytest.raises(MessageError) as info:
        decode_torque(torque_message(torque))
    assert reason in str(info.value)


def test_external_torque_needs_the_joint_and_one_effort():
    msg = torque_message(0.01)
    msg.name = ["wrist"]
    with pytest.raises(MessageError, match="expected joint \\['mcp'\\] with one effort"):
        decode_torque(msg)
    msg = torque_message(0.01)
    msg.effort = []
    with pytest.raises(MessageError, match="0 efforts"):
        decode_torque(msg)


def test_replan_stats_round_trip_and_reject_nan():
    from finger_tap.ros.messages import decode_replan, replan_message

    msg = deserialize_message(serialize_message(replan_message(0.031, 0.009, 0.0095, 10.5, 12, 1, 3)),
                              Float64MultiArray)
    assert decode_replan(msg) == {"wall_time": 0.031, "J": 0.009, "previous_J": 0.0095, "boundary_time": 10.5,
                                  "published": 12.0, "dropped": 1.0, "kept": 3.0}
    msg.data[1] = math.nan
    with pytest.raises(MessageError, match="non-finite"):
        decode_replan(msg)


def test_messages_missing_from_a_publishers_sequence_are_counted_valid_or_not():
    """Rejected plus never arrived adds up to what each publisher sent between its first and last message seen, and
    plus those sent before the first seen, to all it sent (its sequence starts at 1)."""
    stream = ExcitationStream()
    good, bad = serialize_message(_excitation(0.1, 0.2)), serialize_message(_excitation(1.5, 0.2))
    first = [(good if k % 2 else bad, {"publication_sequence_number": k, "publisher_gid": {"data": b"a"}})
             for k in (1, 2, 3, 7, 8)]  # 4, 5, 6 dropped
    other = [(bad, {"publication_sequence_number": k, "publisher_gid": {"data": b"b"}}) for k in (11, 10, 13)]
    commands, errors = stream.decode(first, lambda info: "")
    assert stream.never_arrived == 3 and len(commands) + len(errors) == 5 and stream.before_first_seen == 0
    stream.decode(other, lambda info: "")  # out of order: 12 missing; 1 to 9 sent before this reader matched "b"
    assert stream.never_arrived == 3 + 1 and stream.before_first_seen == 9
    many = [(bad, {"publication_sequence_number": 5, "publisher_gid": {"data": b"x" + bytes([k])}}) for k in range(100)]
    stream.decode(many, lambda info: "")  # at most MAX_PUBLISHERS tallied: memory bounded
    assert len(stream._tally) == ExcitationStream.MAX_PUBLISHERS and stream.never_arrived == 4


def _nudged(value: float, outward: float) -> float:
    """The next float beyond ``value`` in the direction of ``outward``."""
    return float(np.nextafter(value, math.copysign(math.inf, outward)))


@pytest.mark.parametrize("muscle", [0, 1])
@pytest.mark.parametrize(("end", "outward"), [(0.0, -1.0), (1.0, 1.0)])
def test_an_excitation_is_accepted_at_0_and_1_and_not_a_float_beyond(muscle, end, outward):
    u = [0.5, 0.5]
    u[muscle] = end
    assert decode_excitation(_excitation(*u)) == tuple(u)
    assert ExcitationStream()._values(serialize_message(_excitation(*u))) == tuple(u)
    u[muscle] = _nudged(end, outward)
    with pytest.raises(MessageError, match=r"outside \[0, 1\]"):
        decode_excitation(_excitation(*u))


@pytest.mark.parametrize(("amplitude", "accepted"), [(0.0, False), (1e-3, True), (math.pi / 2, True),
                                                     (_nudged(math.pi / 2, 1.0), False)])
def test_a_sets_amplitude_is_in_0_to_pi_over_2_open_at_0(amplitude, accepted):
    msg = coefficients_message(load_coefficients(COEFFICIENTS))
    msg.data[1] = amplitude
    if accepted:
        assert decode_coefficients(msg, 7).excitation.amplitude == amplitude
    else:
        with pytest.raises(MessageError, match=r"amplitude .* rad outside \(0, pi/2\]"):
            decode_coefficients(msg, 7)


def test_the_largest_messages_of_order_50_decode_and_one_value_more_than_any_is_refused():
    """An order-50 set (101 coefficients a muscle) with its start and boundary, and a schedule entry of it with its
    start: the longest messages there are. The bound, 218 values, is every header's length plus 2 x 101."""
    c = np.zeros(101)
    c[0] = 1.0  # u = 0.5
    exc = Excitation(6.0, c, c.copy(), 0.31)
    state = State.of(0.01, 11.0, (0.02, 0.3), (0.17, 0.18))
    coefficients = coefficients_message(exc, state, 5 * 10**9)
    assert len(coefficients.data) == 2 + 6 + 2 + 202 and decode_coefficients(coefficients).excitation.order == 50
    schedule = schedule_message(Playback(exc, 5 * 10**9, 10**9, 1_000_000, 1, state))
    assert len(schedule.data) == 6 + 2 + 6 + 202 and decode_schedule(schedule).excitation.order == 50
    with pytest.raises(MessageError, match="219 values, more than the 218 of any finger_tap message"):
        decode_coefficients(Float64MultiArray(data=[0.5] * 219))
    with pytest.raises(MessageError) as within:  # 218 values are checked for what they are
        decode_coefficients(Float64MultiArray(data=[0.5] * 218))
    assert "more than" not in str(within.value)


def test_a_hand_typed_length_that_only_one_header_fits_is_decoded_and_others_are_not():
    """Without a layout: 2 + 2 (2K + 1) values are a set, 8 + 2 (2K + 1) one with its start; 17 values fit neither
    (15 after 2 values, 9 after 8: odd), nor 11 or 5 (no 2K + 1 >= 3 a muscle)."""
    c = [1.0, 0.1, 0.2]  # order 1
    exc = Excitation(6.0, np.array(c), np.array(c), 0.31)
    assert decode_coefficients(Float64MultiArray(data=list(coefficients_message(exc).data))).excitation.order == 1
    for size in (17, 11, 5):
        with pytest.raises(MessageError, match=f"{size} values: not a coefficient set"):
            decode_coefficients(Float64MultiArray(data=[6.0, 0.31] + [0.1] * (size - 2)))


@pytest.mark.parametrize("dims", [[("muscle", 2)], [("joint", 2), ("paper_coefficient", 15)],
                                  [("muscle", 3), ("paper_coefficient", 15)],
                                  [("muscle", 2), ("paper_coefficient", 15), ("extra", 1)],
                                  [("muscle", 2), ("coefficient", 15)], [("muscle", 2), ("zeta", 15)],
                                  [("muscle", 2), ("paper_coefficient", 16)]])
def test_a_coefficient_layout_other_than_muscle_by_paper_coefficient_is_refused(dims):
    msg = coefficients_message(load_coefficients(COEFFICIENTS))
    msg.layout.dim = _dims(*dims)
    with pytest.raises(MessageError, match="does not fit"):
        decode_coefficients(msg, 7)


def test_a_schedule_needs_its_layout_and_a_first_sequence_of_at_least_1():
    msg = _schedule()
    msg.layout.dim[1].label = "coefficient"
    with pytest.raises(MessageError, match="not an excitation_schedule layout"):
        decode_schedule(msg)
    msg = _schedule()
    msg.data[3] = 0.0  # first_sequence: sequence numbers start at 1
    with pytest.raises(MessageError, match="whole non-negative times and counts"):
        decode_schedule(msg)


def test_an_external_torque_is_accepted_at_its_limit_and_needs_a_stamp_at_or_after_0():
    for torque in (-10.0, 10.0):
        assert decode_torque(torque_message(torque))[1] == torque
        with pytest.raises(MessageError, match=r"in \[-10, 10\] N m"):
            decode_torque(torque_message(_nudged(torque, torque)))
    msg = torque_message(0.01)
    msg.header.stamp.sec = -1
    with pytest.raises(MessageError, match="is not a time"):
        decode_torque(msg)


def _big_endian_array(labels: list[str], values: list[float]) -> bytes:
    """A Float64MultiArray in big-endian CDR (encapsulation 0x0000), written out field by field."""
    import struct

    body = bytearray(struct.pack(">I", len(labels)))
    for label in labels:
        text = label.encode() + b"\0"
        body += b"\0" * (-len(body) % 4) + struct.pack(">I", len(text)) + text
        body += b"\0" * (-len(body) % 4) + struct.pack(">II", 2, 2)  # size, stride
    body += b"\0" * (-len(body) % 4) + struct.pack(">II", 0, len(values))  # data_offset, count
    body += b"\0" * (-len(body) % 8) + struct.pack(f">{len(values)}d", *values)
    return b"\x00\x00\x00\x00" + bytes(body)


@pytest.mark.parametrize("label", ["", "m", "mu", "muscle", "muscle_x"])
@pytest.mark.parametrize("count", [1, 2, 3])
def test_whole_cdr_arrays_parse_in_either_byte_order_and_one_byte_short_do_not(label, count):
    """The walk checks each field's alignment (4 for counts, 8 for the doubles, from after the 4-byte header):
    labels of every length mod 4 move the doubles' padding."""
    msg = Float64MultiArray(data=[0.5] * count)
    msg.layout.dim = _dims((label, 2))
    little, big = serialize_message(msg), _big_endian_array([label], [0.5] * count)
    assert len(little) == len(big)
    for raw in (little, big):
        assert _float64_array_parses(raw) and not _float64_array_parses(raw[:-1])


def test_a_stamp_going_backwards_is_told_in_seconds():
    order = StampOrder()
    order.check(10_000_000_000)
    with pytest.raises(MessageError, match=r"stamp 9\.000000 s went backwards \(last 10\.000000 s\)"):
        order.check(9_000_000_000)


def test_a_publishers_first_message_is_sequence_1():
    """Sequence numbers start at 1: a publisher seen at 1 and 3 never delivered 2."""
    stream = ExcitationStream()
    good = serialize_message(_excitation(0.1, 0.2))
    commands, errors = stream.decode([(good, _info(1)), (good, _info(3))], lambda info: "")
    assert [c.sequence for c in commands] == [1, 3] and errors == [] and stream.never_arrived == 1


def test_rejections_warn_again_exactly_one_second_later_by_default(capfd):
    now = [0.0]
    rejections = Rejections(rclpy.logging.get_logger("rejections_default"), clock=lambda: now[0])
    for t in (0.0, 0.999, 1.0, 1.5):
        now[0] = t
        rejections.reject("muscle_excitation", MessageError(f"at {t}"))
    lines = [line.split("]: ")[1] for line in capfd.readouterr().err.splitlines() if "[rejections_default]" in line]
    assert lines == ["rejected message on 'muscle_excitation' (1 so far): at 0.0",
                     "rejected message on 'muscle_excitation' (3 so far): at 1.0"]


def test_message_templates_start_at_zero():
    """A template published before it is filled is a zero excitation, a finger at rest at time 0."""
    assert decode_excitation(excitation_message()) == (0.0, 0.0)
    assert decode_joint_state(joint_state_message()) == (0, 0.0, 0.0) and list(joint_state_message().effort) == [0.0]
    assert decode_muscle_states(muscle_states_message()).tolist() == [[0.0] * 5] * 2


NODE_STATES = [("muscle", 2), ("excitation,activation,fiber_length,fiber_velocity,tendon_force", 5)]


@pytest.mark.parametrize(("dims", "offset"), [
    ([("muscle", 2), ("theta", 5)], 0), ([*NODE_STATES, ("extra", 1)], 0), ([("muscle", 1), NODE_STATES[1]], 0),
    ([("muscle", 3), NODE_STATES[1]], 0),
    ([("muscle", 2)], 0), (NODE_STATES, 1),
])
def test_a_muscle_states_layout_must_be_the_nodes_own(dims, offset):
    msg = muscle_states_message()
    assert [(d.label, d.size) for d in msg.layout.dim] == NODE_STATES
    msg.layout.dim = _dims(*dims)
    msg.layout.data_offset = offset
    with pytest.raises(MessageError, match=r"layout \[.*\] offset \d+, expected"):
        decode_muscle_states(msg)


def test_a_layout_is_told_in_its_first_four_dimensions():
    msg = muscle_states_message()
    msg.layout.dim = _dims(*((f"d{k}", k) for k in range(6)))
    with pytest.raises(MessageError, match=r"layout \[\('d0', 0\), \('d1', 1\), \('d2', 2\), \('d3', 3\)\] offset"):
        decode_muscle_states(msg)


def test_the_stream_rejects_just_beyond_0_and_1_on_its_fast_path():
    stream = ExcitationStream()
    for u in ((_nudged(0.0, -1.0), 0.5), (0.5, _nudged(0.0, -1.0)), (_nudged(1.0, 1.0), 0.5), (0.5, _nudged(1.0, 1.0))):
        with pytest.raises(MessageError, match=r"outside \[0, 1\]"):
            stream._values(serialize_message(_excitation(*u)))


def test_at_most_64_publishers_are_tallied_and_a_repeated_sequence_is_not_a_negative_loss():
    assert ExcitationStream.MAX_PUBLISHERS == 64
    stream = ExcitationStream()
    good = serialize_message(_excitation(0.1, 0.2))
    stream.decode([(good, _info(5)), (good, _info(5)), (good, _info(6))], lambda info: "")  # 5 twice
    assert stream.never_arrived == 0


def test_a_message_without_a_sequence_number_is_rejected_and_the_batch_goes_on():
    stream = ExcitationStream()
    good = serialize_message(_excitation(0.1, 0.2))
    nothing = {"publisher_gid": {"data": b"g"}}  # no publication_sequence_number
    commands, errors = stream.decode([(good, nothing), (good, {**nothing, "publication_sequence_number": 0}),
                                      (good, _info(2))], lambda info: "")
    assert [c.sequence for c in commands] == [2] and stream.never_arrived == 0  # 0 is no sequence number: untallied
    assert [str(e) for e in errors] == ["no publication sequence number from the middleware"] * 2


def _with_label(length: int) -> bytes:
    msg = _excitation(0.1, 0.2)
    msg.layout.dim = _dims(("m" * length, 2))
    return serialize_message(msg)


def test_room_is_left_for_64_bytes_of_a_hand_typed_layout_and_no_more():
    """The node's message is 52 bytes; one with a 71-character label is 116 (52 + 64): checked in full and refused
    for its layout; the next size, 124 bytes, is refused unread, as a flood of large arrays is."""
    stream = ExcitationStream()
    assert stream.size == 52 and len(_with_label(71)) == 116 and len(_with_label(72)) == 124
    with pytest.raises(MessageError, match="layout"):
        stream._values(_with_label(71))
    with pytest.raises(MessageError, match="124 bytes, far more than a muscle_excitation"):
        stream._values(_with_label(72))


def test_a_boundary_at_the_clocks_origin_is_a_boundary():
    msg = coefficients_message(load_coefficients(COEFFICIENTS), None, 0)
    assert msg.layout.data_offset == 4 and decode_coefficients(msg, 7).boundary_ns == 0


def test_a_boundary_of_fractional_seconds_is_refused_whichever_way_it_rounds():
    msg = coefficients_message(load_coefficients(COEFFICIENTS), None, 10**9)
    for sec in (3.4, 3.6):
        msg.data[2] = sec
        with pytest.raises(MessageError, match="must be whole s"):
            decode_coefficients(msg, 7)


def test_a_layout_claiming_fewer_coefficients_than_the_data_holds_is_refused():
    msg = coefficients_message(load_coefficients(COEFFICIENTS))
    msg.layout.dim[1].size = 14
    with pytest.raises(MessageError, match="does not fit 32 values"):
        decode_coefficients(msg, 7)


def _schedule() -> Float64MultiArray:
    return schedule_message(Playback(load_coefficients(COEFFICIENTS), 5 * 10**9, 10**9, 1_000_000, 1))


def test_a_schedule_layout_is_refused_unless_it_fits_its_data_after_the_header():
    one = _schedule()
    one.layout.dim = _dims(("paper_coefficient", 15))
    short = _schedule()
    short.layout.dim[1].size = 14  # 2 x 14 after the 8 header values: 36, not 38
    early = _schedule()
    early.data = list(early.data)[1:]  # 37 values: 5 + 2 x 16 would fit, but the header has 6
    early.layout.data_offset, early.layout.dim[1].size = 5, 16
    for msg in (one, short, early):
        with pytest.raises(MessageError, match="not an excitation_schedule layout"):
            decode_schedule(msg)
    bare = _schedule()
    bare.data = list(bare.data)[:6] + list(bare.data)[8:]  # the schedule header, then straight to coefficients
    bare.layout.data_offset = 6
    with pytest.raises(MessageError, match="header of 0 values, expected 2 \\(frequency, amplitude\\)"):
        decode_schedule(bare)


@pytest.mark.parametrize(("index", "value"), [(0, -1.0), (1, 1e9), (5, 1e9), (2, 0.0), (3, 1.4), (0, 2.5), (0, 2.6)])
def test_a_schedule_header_must_be_whole_times_and_counts(index, value):
    """Grid and set origins in whole s and ns below 1e9, a sample period and a first sequence of at least 1."""
    msg = _schedule()
    msg.data[index] = value
    with pytest.raises(MessageError, match="is not whole non-negative times and counts"):
        decode_schedule(msg)


def test_a_schedule_may_have_a_1_ns_sample_period():
    msg = _schedule()
    msg.data[2] = 1.0
    assert decode_schedule(msg).sample_period_ns == 1


@pytest.mark.parametrize("names", [["a"], ["z"], ["mcp", "mcp"]])
def test_a_joint_state_or_torque_must_name_mcp_alone(names):
    msg = joint_state_message()
    msg.name = names
    with pytest.raises(MessageError, match="expected joint"):
        decode_joint_state(msg)
    torque = torque_message(0.01)
    torque.name = names
    with pytest.raises(MessageError, match="expected joint"):
        decode_torque(torque)


def test_a_joint_state_or_torque_with_two_values_is_refused_and_long_name_lists_are_cut_at_3():
    msg = joint_state_message()
    msg.position = [0.0, 0.0]
    with pytest.raises(MessageError, match="2 positions"):
        decode_joint_state(msg)
    torque = torque_message(0.01)
    torque.effort = [0.0, 0.0]
    with pytest.raises(MessageError, match="2 efforts"):
        decode_torque(torque)
    for names, shown in ((["a", "b", "c"], "['a', 'b', 'c'], "), (["a", "b", "c", "d"], "['a', 'b', 'c']..., ")):
        msg, torque = joint_state_message(), torque_message(0.01)
        msg.name = torque.name = names
        with pytest.raises(MessageError, match=re.escape(f"got names {shown}")):
            decode_joint_state(msg)
        with pytest.raises(MessageError, match=re.escape(f"got names {shown}")):
            decode_torque(torque)


def test_a_non_finite_joint_state_says_which_value():
    msg = joint_state_message()
    msg.velocity = [math.inf]
    with pytest.raises(MessageError, match=re.escape("non-finite position 0.0 or velocity inf")):
        decode_joint_state(msg)
    msg.velocity, msg.position = [0.0], [math.nan]
    with pytest.raises(MessageError, match=re.escape("non-finite position nan or velocity 0.0")):
        decode_joint_state(msg)


def test_a_joint_stamp_has_nanoseconds_in_0_to_1e9():
    msg = joint_state_message()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 3, 0
    assert decode_joint_state(msg)[0] == 3 * 10**9
    msg.header.stamp.nanosec = 10**9
    with pytest.raises(MessageError, match="nanosec 1000000000 outside"):
        decode_joint_state(msg)


def test_only_the_two_cdr_encapsulations_and_whole_layouts_parse():
    big = _big_endian_array(["muscle"], [0.5, 0.5])
    assert _float64_array_parses(big) and not _float64_array_parses(b"\x00\x02" + big[2:])
    layout = _with_label(6)
    assert all(not _float64_array_parses(layout[:n]) for n in range(4, 33))  # cut inside the layout


def test_the_tally_follows_each_publishers_highest_sequence_out_of_order():
    """1, 5, 3: the last seen is 5, the first 1; 2 and 4 never arrived."""
    stream = ExcitationStream()
    good = serialize_message(_excitation(0.1, 0.2))
    stream.decode([(good, _info(1)), (good, _info(5)), (good, _info(3))], lambda info: "")
    assert stream.never_arrived == 2


def test_a_schedule_layout_of_three_dimensions_or_another_label_is_refused():
    three = _schedule()
    three.layout.dim = [*three.layout.dim, *_dims(("extra", 0))]
    zeta = _schedule()
    zeta.layout.dim[1].label = "zeta"
    for msg in (three, zeta):
        with pytest.raises(MessageError, match="not an excitation_schedule layout"):
            decode_schedule(msg)


def test_a_schedules_origins_keep_their_nanoseconds():
    playback = Playback(load_coefficients(COEFFICIENTS), 1_700_000_000_123_456_789, 1_700_000_000_987_654_321,
                        1_000_000, 7)
    back = decode_schedule(schedule_message(playback))
    assert (back.set_origin_ns, back.grid_origin_ns) == (1_700_000_000_123_456_789, 1_700_000_000_987_654_321)


def test_a_boundary_of_fractional_nanoseconds_is_refused_whichever_way_it_rounds():
    msg = coefficients_message(load_coefficients(COEFFICIENTS), None, 10**9)
    for nanosec in (5.4, 5.6):
        msg.data[3] = nanosec
        with pytest.raises(MessageError, match="whole ns"):
            decode_coefficients(msg, 7)


def test_an_external_torques_stamp_has_nanoseconds_below_1e9():
    msg = torque_message(0.01)
    msg.header.stamp.nanosec = 10**9
    with pytest.raises(MessageError, match="is not a time"):
        decode_torque(msg)


@pytest.mark.parametrize("velocities", [[], [0.0, 0.0]])
def test_a_joint_state_needs_one_velocity(velocities):
    msg = joint_state_message()
    msg.velocity = velocities
    with pytest.raises(MessageError, match=f"{len(velocities)} velocities"):
        decode_joint_state(msg)


def test_a_fixed_layout_joint_state_has_nanoseconds_below_1e9():
    from finger_tap.ros.messages import JointStream

    joints = JointStream()
    raw = joints.layout.encode(np.array([[3, 10**9, 0.1, 0.0, 0.0]], dtype=object))[0]
    with pytest.raises(MessageError, match="nanosec 1000000000 outside"):
        joints.decode(raw)


def test_an_array_with_nothing_in_it_is_a_whole_message():
    """No dimensions, no data: 16 bytes, the walk ending exactly at the end of the count (rclpy pads to 20)."""
    raw = serialize_message(Float64MultiArray())[:16]
    assert _float64_array_parses(raw) and list(deserialize_message(raw, Float64MultiArray).data) == []
