"""Laws that hold for every input (hypothesis): the Thelen curves' monotonicity and continuity, the
Fourier forms' equivalence, the message codecs' round trips, the parameter validation's ranges."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from finger_tap.model import Excitation, State, default_plant, linear_to_paper, paper_to_linear
from finger_tap.model.muscle import fiber_velocity, tendon_force
from finger_tap.model.parameter_file import ParameterError
from finger_tap.model.plant import PLANT_SCHEMA, plant_from_dict
from finger_tap.optim.task import TASK_SCHEMA, task_from_dict
from finger_tap.ros.messages import (
    ExcitationStream,
    JointStream,
    MuscleStream,
    coefficients_message,
    cost_message,
    decode_coefficients,
    decode_cost,
)

P = default_plant()
EPS_TOE, K_LIN = P.tendon_toe_strain, P.tendon_linear_stiffness
AF, FLEN = P.muscle.force_velocity_shape, P.muscle.max_lengthening_force
SETTINGS = settings(max_examples=300, deadline=None, derandomize=True)

strains = st.floats(-0.05, 0.2, allow_nan=False)
activations = st.floats(0.01, 1.0)
force_lengths = st.floats(0.05, 1.0)
forces = st.floats(-0.5, 2.0, allow_nan=False)
finite = st.floats(-1e6, 1e6, allow_nan=False)


@SETTINGS
@given(strains, st.floats(1e-9, 0.05))
def test_tendon_force_never_falls_and_its_slope_bounds_each_step(eps, step):
    (f0, k0), (f1, k1) = tendon_force(eps, EPS_TOE, K_LIN), tendon_force(eps + step, EPS_TOE, K_LIN)
    assert f1 >= f0 and k0 >= 0.0 and f0 >= 0.0
    # convex up to the toe, linear beyond: the slope never falls, so the step lies between both slopes
    assert k1 >= k0
    assert k0 * step * (1 - 1e-9) - 1e-15 <= f1 - f0 <= k1 * step * (1 + 1e-9) + 1e-15


@SETTINGS
@given(activations, force_lengths, forces, st.floats(1e-9, 1e-3))
def test_fibre_velocity_rises_with_force_continuously(a, f_l, f_ce, step):
    (v0, s0), (v1, s1) = fiber_velocity(a, f_l, f_ce, AF, FLEN), fiber_velocity(a, f_l, f_ce + step, AF, FLEN)
    assert s0 > 0.0 and s1 > 0.0
    assert v1 > v0
    assert v1 - v0 <= max(s0, s1) * step * (1 + 1e-6) + 1e-12  # no jump: the step is bounded by the slope


@SETTINGS
@given(activations, force_lengths, forces)
def test_fibre_velocity_has_the_sign_of_force_above_isometric(a, f_l, f_ce):
    v, _ = fiber_velocity(a, f_l, f_ce, AF, FLEN)
    isometric = a * f_l
    assert math.copysign(1.0, v) == math.copysign(1.0, f_ce - isometric) or abs(f_ce - isometric) < 1e-12
    assert fiber_velocity(a, f_l, isometric, AF, FLEN)[0] == pytest.approx(0.0, abs=1e-12)


def _paper_of(order: int) -> st.SearchStrategy[np.ndarray]:
    """Paper-form coefficients [A0, A1..AK, B1..BK] of order K."""
    return st.tuples(st.floats(-2, 2), st.lists(st.floats(0, 1), min_size=order, max_size=order),
                     st.lists(st.floats(-math.pi, math.pi), min_size=order, max_size=order)).map(
        lambda c: np.array([c[0], *c[1], *c[2]]))


pairs = st.integers(1, 9).flatmap(lambda k: st.tuples(_paper_of(k), _paper_of(k)))


@SETTINGS
@given(pairs, st.floats(0.5, 12.0), st.floats(0.0, 2.0))
def test_the_paper_and_linear_forms_are_one_series(paper, f, t):
    k = (len(paper[0]) - 1) // 2
    series = [p[0] / 2 + sum(p[n] * math.cos(2 * math.pi * n * f * t + p[k + n]) for n in range(1, k + 1))
              for p in paper]
    exc = Excitation(f, *paper)
    np.testing.assert_allclose(exc.evaluate(t)[0], series, atol=1e-12)
    np.testing.assert_allclose(Excitation.from_linear(f, exc.linear).evaluate(t)[0], series, atol=1e-12)
    np.testing.assert_allclose(paper_to_linear(linear_to_paper(exc.linear)), exc.linear, atol=1e-12)


feasible = st.lists(st.floats(0.0, 1.0), min_size=2, max_size=2)


@SETTINGS
@given(st.lists(feasible, min_size=1, max_size=20))
def test_excitation_stream_round_trip(rows):
    stream = ExcitationStream()
    raw = stream.encode(np.array(rows))
    assert [deserialize_message(r, Float64MultiArray).data.tolist() for r in raw] == rows
    commands, errors = stream.decode([(r, {"publication_sequence_number": k + 1}) for k, r in enumerate(raw)],
                                     lambda info: "/g")
    assert errors == [] and [list(c.u) for c in commands] == rows


@SETTINGS
@given(st.lists(st.tuples(st.integers(0, 2**31 * 10**9 - 1), finite, finite, finite), min_size=1, max_size=10))
def test_joint_stream_round_trip(rows):
    """Stamps up to the int32 seconds of builtin_interfaces/Time."""
    stream = JointStream()
    stamps, position, velocity, effort = (list(x) for x in zip(*rows, strict=True))
    for raw, (stamp, p, v, e) in zip(stream.encode(stamps, position, velocity, effort), rows, strict=True):
        msg = deserialize_message(raw, JointState)
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamp and list(msg.effort) == [e]
        assert stream.decode(raw) == (stamp, p, v)


@SETTINGS
@given(st.lists(st.lists(finite, min_size=10, max_size=10), min_size=1, max_size=5))
def test_muscle_stream_round_trip(rows):
    stream = MuscleStream()
    for raw, row in zip(stream.encode(np.array(rows)), rows, strict=True):
        assert deserialize_message(raw, Float64MultiArray).data.tolist() == row
        assert stream.decode(raw).ravel().tolist() == row


@SETTINGS
@given(finite, finite, finite)
def test_cost_round_trip(j1, j2, j):
    assert decode_cost(cost_message(j1, j2, j)) == (j1, j2, j)


@settings(SETTINGS, max_examples=40)  # each decode checks 0 <= u <= 1 on 4096 samples
@given(st.floats(0.2, 0.45), st.lists(st.floats(0, 0.05), min_size=7, max_size=7),
       st.lists(st.floats(-math.pi, math.pi), min_size=14, max_size=14), st.floats(0.5, 12.0),
       st.booleans(), st.floats(-0.3, 0.3), st.floats(-10, 10), st.none() | st.integers(0, 2 ** 31 * 10 ** 9 - 1))
def test_coefficients_round_trip(a0, amps, phases, f, with_start, theta, omega, boundary_ns):
    flexor = np.array([2 * a0, *amps, *phases[:7]])
    extensor = np.array([2 * (1 - a0 - 0.2), *amps[::-1], *phases[7:]])
    exc = Excitation(f, flexor, extensor, 0.31)
    start = State.of(theta, omega, (0.02, 0.3), (0.17, 0.18)) if with_start else None
    back, back_start, back_boundary = decode_coefficients(coefficients_message(exc, start, boundary_ns), 7)
    assert back.frequency == f and back.amplitude == 0.31 and back_boundary == boundary_ns
    np.testing.assert_array_equal(back.flexor, flexor)
    np.testing.assert_array_equal(back.extensor, extensor)
    assert (back_start is None) == (start is None)
    if start is not None:
        np.testing.assert_array_equal(back_start.array, start.array)


#: Every parameter with its schema entry and the reader that validates it.
SCHEMAS = {**{k: (spec, plant_from_dict) for k, spec in PLANT_SCHEMA.items()},
           **{k: (spec, task_from_dict) for k, spec in TASK_SCHEMA.items()}}
RANGED = sorted(k for k, (spec, _) in SCHEMAS.items() if not math.isinf(spec.high))


@SETTINGS
@given(st.sampled_from(sorted(SCHEMAS)), st.floats(1e-6, 1.0))
def test_a_value_below_its_range_is_rejected_naming_it(key, below):
    spec, read = SCHEMAS[key]
    value = spec.low - below * max(1.0, abs(spec.low))
    with pytest.raises(ParameterError, match=f"'{key}' must be (an integer|a finite number) in"):
        read({key: math.floor(value) if spec.integer else value})
    if spec.low_open:
        with pytest.raises(ParameterError, match=f"'{key}'"):
            read({key: spec.low})


@SETTINGS
@given(st.sampled_from(RANGED), st.floats(1e-6, 1.0))
def test_a_value_above_its_range_is_rejected_and_its_top_accepted(key, above):
    spec, read = SCHEMAS[key]
    value = spec.high + above * spec.high
    with pytest.raises(ParameterError, match=f"'{key}' must be (an integer|a finite number) in"):
        read({key: math.ceil(value) if spec.integer else value})
    assert spec.accepts(spec.high) and not spec.accepts(math.nextafter(spec.high, math.inf))


@SETTINGS
@given(st.sampled_from(sorted(TASK_SCHEMA)), st.floats(0.0, 1.0))
def test_a_task_value_inside_its_range_is_taken_as_given(key, fraction):
    spec = TASK_SCHEMA[key]
    value = spec.low + fraction * (spec.high - spec.low)
    value = round(value) if spec.integer else value
    assume(value > spec.low or not spec.low_open)
    assert getattr(task_from_dict({key: value}), key.split(".", 1)[1]) == value
