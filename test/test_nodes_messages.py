"""Message codecs and the shared rejection counter (no processes)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64MultiArray

from finger_tap.model import load_coefficients
from finger_tap.ros.messages import (
    ExcitationStream,
    MessageError,
    Rejections,
    StampOrder,
    coefficients_message,
    cost_message,
    decode_coefficients,
    decode_cost,
    decode_excitation,
    decode_joint_state,
    decode_muscle_states,
    excitation_message,
    joint_state_message,
    muscle_states_message,
    set_stamp,
)

COEFFICIENTS = "config/coefficients_6hz.yaml"


class FakeLogger:
    def __init__(self) -> None:
        self.lines: list[tuple[str, dict]] = []

    def warning(self, message: str, **kwargs: object) -> bool:
        self.lines.append((message, kwargs))
        return True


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


def test_coefficients_round_trip_carries_frequency_and_amplitude():
    exc = load_coefficients(COEFFICIENTS)
    msg = coefficients_message(exc, 0.31)
    assert msg.layout.data_offset == 2 and len(msg.data) == 32
    back = decode_coefficients(msg, 7)
    assert back.frequency == exc.frequency and back.amplitude == 0.31
    np.testing.assert_array_equal(back.extensor, exc.extensor)
    msg.data[2] = 5.0  # A0 = 5: u far above 1
    with pytest.raises(MessageError, match=r"\[0, 1\]"):
        decode_coefficients(msg, 7)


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


def test_rejections_count_per_topic_and_throttle():
    logger = FakeLogger()
    rejections = Rejections(logger, throttle=2.0)
    for _ in range(3):
        rejections.reject("muscle_excitation", MessageError("x"))
    rejections.reject("joint_states", MessageError("y"))
    assert rejections.counts == {"muscle_excitation": 3, "joint_states": 1}
    assert rejections.summary() == "rejected 4 messages (joint_states: 1, muscle_excitation: 3)"
    assert all(kwargs == {"throttle_duration_sec": 2.0} for _, kwargs in logger.lines)


def test_excitation_stream_bytes_are_the_messages_rclpy_serializes():
    stream = ExcitationStream()
    u = np.random.default_rng(0).uniform(0.0, 1.0, (50, 2))
    raw = stream.encode(u)
    assert all(r == serialize_message(_excitation(a, b)) for r, (a, b) in zip(raw, u, strict=True))
    decoded, errors = stream.decode(raw)
    assert errors == [] and np.array_equal(decoded, u)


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
           serialize_message(_excitation(0.5, 0.6))]
    decoded, errors = stream.decode(raw)
    np.testing.assert_array_equal(decoded, [[0.1, 0.2], [0.3, 0.4], [0.5, 0.6]])
    assert [type(e) for e in errors] == [MessageError] * 3
    assert "outside [0, 1]" in str(errors[0]) and "non-finite" in str(errors[1]) and "undecodable" in str(errors[2])
