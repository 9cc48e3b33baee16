"""Finger equation of motion, initial state, stiffness estimate and conservation."""

import math

import numpy as np
import pytest

from finger_tap.model import Excitation, default_plant, load_coefficients, simulate, static_start
from finger_tap.model import layout as L
from finger_tap.model.dynamics import (
    _quadratic,
    derivatives,
    derivatives_with_partials,
    quadratic_weights,
    rk4_step,
    substep_count,
    substep_fractions,
)
from finger_tap.model.muscle import musculotendon_length, tendon_force
from finger_tap.optim import default_task

P = default_plant()
DATA = __import__("pathlib").Path(__file__).parent / "data"


def _without_muscles():
    p = P.packed.copy()
    p[L.FLEXOR + L.F_MAX] = 0.0
    p[L.EXTENSOR + L.F_MAX] = 0.0
    return p


@pytest.mark.parametrize("theta", [-1.0, 0.0, 0.31, 1.2])
def test_gravity_only_acceleration(theta):
    p = _without_muscles()
    d = derivatives(theta, 0.7, 0.3, 0.3, 0.17, 0.17, 0.5, 0.5, p)
    f = P.finger
    assert d[0] == 0.7
    assert d[1] == pytest.approx(f.mass * f.gravity * f.com_distance * math.cos(theta) / f.inertia, rel=1e-14)


def test_muscle_torque_enters_with_moment_arms():
    p = P.packed
    theta, lf, le = 0.1, 0.17, 0.172
    d = derivatives(theta, 0.0, 0.5, 0.5, lf, le, 0.5, 0.5, p)
    ft = [
        tendon_force((musculotendon_length(theta, p, base) - lce) / 0.15 - 1, P.tendon_toe_strain,
                     P.tendon_linear_stiffness)[0]
        for base, lce in ((L.FLEXOR, lf), (L.EXTENSOR, le))
    ]
    f = P.finger
    torque = 0.01 * 310.5 * ft[0] - 0.01 * 102.5 * ft[1]
    assert ft[0] > 0 and ft[1] > 0
    assert d[1] == pytest.approx((f.mass * f.gravity * f.com_distance * math.cos(theta) + torque) / f.inertia)


def test_pendulum_without_muscles_conserves_energy():
    p = _without_muscles()
    f = P.finger
    energy = lambda th, om: 0.5 * f.inertia * om**2 - f.mass * f.gravity * f.com_distance * math.sin(th)  # noqa: E731
    x = (0.0, 0.0, 0.01, 0.01, 0.17, 0.17)
    e0 = energy(x[0], x[1])
    for _ in range(4000):  # 2 s at 0.5 ms: the finger swings like a pendulum
        x = rk4_step(*x, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 5e-4, p)
    assert abs(x[0]) > 0.1
    assert energy(x[0], x[1]) == pytest.approx(e0, abs=1e-9 * f.mass * f.gravity * f.com_distance)


def test_initial_state_is_static_equilibrium():
    exc = load_coefficients(DATA / "coefficients_2hz.yaml")
    u0 = exc.evaluate(0.0)[0]
    x0 = default_task().matching(exc).start_state(P, exc).array
    assert x0[0] == 0.0
    assert x0[1] == pytest.approx(2 * math.pi * 2.0 * 0.31)
    assert x0[2:4] == pytest.approx(np.clip(u0, 0.01, 1.0))
    d = derivatives(*x0, *u0, P.packed)
    assert abs(d[4]) < 1e-9 and abs(d[5]) < 1e-9  # fibre velocities vanish


def test_stiffness_estimate_matches_jacobian_spectral_radius():
    # A state far from tapping (both muscles idle, finger flexed by gravity) is stiff.
    exc = Excitation(2.0, np.zeros(15), np.zeros(15))
    tr = simulate(P, exc, static_start(P, 0.0, 0.0, exc.evaluate(0.0)[0]), 0.3, dt_out=1e-3)
    p = P.packed
    ratios = []
    for i in range(0, tr.t.size, 10):
        x = np.array([tr.theta[i], tr.omega[i], *tr.activation[i], *tr.fiber_length[i]])
        u = tr.excitation[i]
        jac = np.empty((6, 6))
        for j in range(6):
            dx = np.zeros(6)
            dx[j] = 1e-7 * max(1.0, abs(x[j]))
            jac[:, j] = (np.array(derivatives(*(x + dx), *u, p)[:6]) - np.array(derivatives(*(x - dx), *u, p)[:6]))
            jac[:, j] /= 2 * dx[j]
        radius = np.abs(np.linalg.eigvals(jac)).max()
        if radius > 1000:
            ratios.append(derivatives(*x, *u, p)[6] / radius)
    assert len(ratios) > 5
    assert 0.8 < min(ratios) and max(ratios) < 1.2


def test_stiff_states_are_substepped_not_diverging():
    # Full flexor, idle extensor: the finger spins and the extensor's fibre gets very stiff
    # (|lambda| ~ 1e5 1/s, far beyond RK4's limit at 0.5 ms); the substeps keep it finite
    # and agreeing with a 20x finer step.
    flexor = np.zeros(15)
    flexor[0] = 2.0
    exc = Excitation(2.0, flexor, np.zeros(15))
    start = static_start(P, 0.0, 2 * math.pi * 2.0 * 0.31, exc.evaluate(0.0)[0])
    coarse = simulate(P, exc, start, 0.3, dt_out=1e-3)
    fine = simulate(P.replace(**{"simulation.time_step": 2.5e-5}), exc, start, 0.3, dt_out=1e-3)
    assert np.all(np.isfinite(coarse.theta))
    assert np.abs(coarse.theta - fine.theta).max() < 1e-4


def test_the_substeps_interpolation_is_exact_for_quadratics_and_its_weights_are_its_slopes():
    """A stiff step's excitation between its start, middle and end samples: the quadratic through them, exact for
    any quadratic in time; its weights are the Lagrange basis (the slopes of the interpolant in each sample)."""
    rng = np.random.default_rng(11)
    for c0, c1, c2 in rng.normal(size=(5, 3)):
        def u(s, c0=c0, c1=c1, c2=c2):
            return c0 + c1 * s + c2 * s * s
        for s in (0.0, 0.13, 0.5, 0.77, 1.0):
            assert _quadratic(u(0.0), u(0.5), u(1.0), s) == pytest.approx(u(s), abs=1e-13)
    for s in (0.0, 0.13, 0.5, 0.77, 1.0):
        weights = quadratic_weights(s)
        assert weights == pytest.approx([_quadratic(1.0, 0.0, 0.0, s), _quadratic(0.0, 1.0, 0.0, s),
                                         _quadratic(0.0, 0.0, 1.0, s)], abs=1e-15)
        assert sum(weights) == pytest.approx(1.0, abs=1e-15)


@pytest.mark.parametrize("m", [2, 3, 7])
def test_substeps_tile_the_step(m):
    """m equal substeps: each starts where the last ended, from 0 to 1, with its middle halfway."""
    fractions = [substep_fractions(i, m) for i in range(m)]
    assert fractions[0][0] == 0.0 and fractions[-1][2] == 1.0
    for (s0, sm, s1), following in zip(fractions, [*fractions[1:], (1.0,)], strict=True):
        assert s1 - s0 == pytest.approx(1.0 / m, abs=1e-15) and sm == pytest.approx((s0 + s1) / 2, abs=1e-15)
        assert s1 == pytest.approx(following[0], abs=1e-15)


@pytest.mark.parametrize(("lambda_h", "substeps"), [(0.5, 1), (2.0, 1), (2.0001, 2), (5.0, 3), (1e9, 256),
                                                    (math.nan, 1)])
def test_a_stiff_step_takes_the_fewest_substeps_that_keep_lambda_h_within_2(lambda_h, substeps):
    """|lambda h| <= STABLE_LAMBDA_H (2) per substep, at most MAX_SUBSTEPS (256); NaN left to the caller."""
    h = 5e-4  # s
    assert substep_count(lambda_h / h, h) == substeps


def test_an_external_torque_accelerates_flexion_by_tau_over_the_inertia():
    """tau_ext (N m, flexion positive, as /external_torque carries it) adds tau / I to theta''; nothing else moves."""
    state = (0.1, 2.0, 0.3, 0.6, 0.176, 0.181, 0.5, 0.2)
    pushed = P.packed.copy()
    pushed[L.EXTERNAL_TORQUE] = 0.02
    for f in (derivatives, derivatives_with_partials):
        free, forced = np.array(f(*state, P.packed)[:7]), np.array(f(*state, pushed)[:7])
        assert forced[1] - free[1] == pytest.approx(0.02 / P.finger.inertia, rel=1e-9)
        assert np.array_equal(np.delete(forced, 1), np.delete(free, 1))
