"""The symbolic CasADi twin of the Thelen model against the numba functions, curve by curve.

Dense grids cover both sides of every branch (tendon slack / toe / linear, passive off / on,
force-velocity below the band / shortening / lengthening / above the band, activation rising /
falling, clamps); values must agree to rounding and CasADi's AD derivatives to the numba
functions' hand-written ones.
"""

import casadi as ca
import numpy as np
import pytest

from finger_tap.model import default_plant
from finger_tap.model import layout as L
from finger_tap.model import muscle as M
from finger_tap.model.dynamics import derivatives
from finger_tap.optim import thelen_casadi as S

p = default_plant().packed
pv = [float(v) for v in p]
RTOL = 1e-12


def _function(expr_of, n_in):
    """CasADi Function of a symbolic curve of n_in scalars, returning (value, gradient)."""
    x = ca.SX.sym("x", n_in)
    y = expr_of(*(x[i] for i in range(n_in)))
    return ca.Function("f", [x], [y, ca.gradient(y, x)])


def _grid_around(points, width, n=400):
    """A dense grid over [min - width, max + width] including each point and its float neighbours."""
    points = np.asarray(points, dtype=float)
    grid = np.linspace(points.min() - width, points.max() + width, n)
    neighbours = np.concatenate([points, np.nextafter(points, -np.inf), np.nextafter(points, np.inf),
                                 points - 1e-9, points + 1e-9])
    return np.sort(np.concatenate([grid, neighbours]))


def test_tendon_force_on_every_branch_with_its_slope():
    eps_toe, k_lin = p[L.EPS_TOE], p[L.K_LIN]
    f = _function(lambda e: S.tendon_force(e, eps_toe, k_lin), 1)
    strains = _grid_around([0.0, eps_toe, p[L.EPS0]], 0.02)
    assert (strains < 0).any() and ((strains > 0) & (strains < eps_toe)).any() and (strains > eps_toe).any()
    for e in strains:
        value, slope = (float(v) for v in f(e))
        want, want_slope = M.tendon_force(e, eps_toe, k_lin)
        assert value == pytest.approx(want, rel=RTOL, abs=1e-15)
        assert slope == pytest.approx(want_slope, rel=1e-10, abs=1e-12)


def test_passive_and_active_force_length_with_slopes():
    k, e0m, denom, gamma = p[L.K_PE], p[L.EPS0M], p[L.PE_DENOM], p[L.GAMMA]
    passive = _function(lambda q: S.passive_force_length(q, k, e0m, denom), 1)
    active = _function(lambda q: S.active_force_length(q, gamma), 1)
    for q in _grid_around([1.0], 0.5):
        value, slope = (float(v) for v in passive(q))
        want, want_slope = M.passive_force_length(q, k, e0m, denom)
        assert value == pytest.approx(want, rel=RTOL, abs=1e-15)
        assert slope == pytest.approx(want_slope, rel=1e-10, abs=1e-15)
        assert float(active(q)[0]) == pytest.approx(M.active_force_length(q, gamma), rel=RTOL)


@pytest.mark.parametrize("a", [0.01, 0.2, 1.0])
@pytest.mark.parametrize("f_l", [0.3, 1.0])
def test_fiber_velocity_on_all_four_pieces_with_its_slope(a, f_l):
    af, flen = p[L.AF], p[L.FLEN]
    f = _function(lambda fce: S.fiber_velocity(a, f_l, fce, af, flen), 1)
    afl = a * f_l
    edge = L.FV_EXTRAP * flen * afl
    forces = _grid_around([0.0, afl, edge], 0.5 * afl)
    assert (forces < 0).any() and (forces > edge).any()
    for fce in forces:
        value, slope = (float(v) for v in f(fce))
        want, want_slope = M.fiber_velocity(a, f_l, fce, af, flen)
        assert value == pytest.approx(want, rel=1e-11, abs=1e-14)
        assert slope == pytest.approx(want_slope, rel=1e-9)


def test_activation_rate_rising_falling_and_clamped():
    t1, t2, a_min = p[L.T_ACT], p[L.T_DEACT], p[L.A_MIN]
    f = _function(lambda u, a: S.activation_rate(u, a, t1, t2, a_min), 2)
    values = _grid_around([0.0, a_min, 0.5, 1.0], 0.05, n=60)
    for u in values:
        for a in values:
            assert float(f([u, a])[0]) == pytest.approx(M.activation_rate(u, a, t1, t2, a_min), rel=RTOL, abs=1e-15)


def test_state_rates_with_the_model_activation_rate_are_the_model_derivatives():
    rng = np.random.default_rng(1)
    x = ca.SX.sym("x", 6)
    u = ca.SX.sym("u", 2)
    rates = [S.activation_rate(u[m], x[2 + m], pv[L.T_ACT], pv[L.T_DEACT], pv[L.A_MIN]) for m in range(2)]
    f = ca.Function("f", [x, u], [S.state_rates(x, rates, pv)])
    l_opt = p[L.FLEXOR + L.L_OPT]
    for _ in range(500):
        state = np.array([rng.uniform(-0.6, 0.6), rng.uniform(-30, 30), rng.uniform(-0.1, 1.1),
                          rng.uniform(-0.1, 1.1), l_opt * rng.uniform(0.95, 1.05), l_opt * rng.uniform(0.95, 1.05)])
        excitation = rng.uniform(-0.1, 1.1, 2)
        want = np.array(derivatives(*state, *excitation, p)[:6])
        np.testing.assert_allclose(np.asarray(f(state, excitation)).ravel(), want, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("a", [0.01, 0.3, 1.0])
@pytest.mark.parametrize("theta", [-0.31, 0.0, 0.31])
def test_static_residual_vanishes_at_the_bisected_fiber_length(a, theta):
    for base in (L.FLEXOR, L.EXTENSOR):
        l_mt = M.musculotendon_length(theta, p, base)
        assert float(S.musculotendon_length(theta, pv, base)) == pytest.approx(l_mt, rel=RTOL)
        l_ce = M.static_fiber_length(a, l_mt, p, base)
        assert abs(float(S.static_residual(a, l_ce, l_mt, pv, base))) < 1e-12
        # and it is the residual the bisection brackets: positive for a shorter fibre
        assert float(S.static_residual(a, l_ce - 1e-4, l_mt, pv, base)) > 0.0
