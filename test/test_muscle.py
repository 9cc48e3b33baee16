"""Thelen 2003 curves and activation dynamics against their defining identities."""

import math
from dataclasses import replace

import numpy as np
import pytest

from finger_tap.model import default_plant
from finger_tap.model import layout as L
from finger_tap.model.muscle import (
    activation_rate,
    active_force_length,
    fiber_velocity,
    musculotendon_length,
    musculotendon_length_slope,
    passive_force_length,
    static_fiber_length,
    tendon_force,
)

P = default_plant()
EPS0 = P.muscle.tendon_strain_at_max_force
EPS_TOE = P.tendon_toe_strain
K_LIN = P.tendon_linear_stiffness
AF, FLEN = P.muscle.force_velocity_shape, P.muscle.max_lengthening_force


def test_tendon_constants_are_opensim_exact():
    # eps_toe = 99 eps0 e^3 / (166 e^3 - 67) ~ 0.609 eps0, k_lin ~ 1.712 / eps0 (Thelen 2003 rounding)
    assert EPS_TOE / EPS0 == pytest.approx(0.609, abs=5e-4)
    assert K_LIN * EPS0 == pytest.approx(1.712, abs=5e-4)


def test_tendon_force_is_one_at_eps0_and_zero_when_slack():
    assert tendon_force(EPS0, EPS_TOE, K_LIN)[0] == pytest.approx(1.0, abs=1e-12)
    assert tendon_force(0.0, EPS_TOE, K_LIN) == (0.0, 0.0)
    assert tendon_force(-0.01, EPS_TOE, K_LIN) == (0.0, 0.0)
    assert tendon_force(EPS_TOE, EPS_TOE, K_LIN)[0] == pytest.approx(L.F_TOE, abs=1e-12)


def test_tendon_force_is_c1_at_the_toe():
    d = 1e-12  # a jump would stay; a continuous curve closes to slope * 2d ~ 1e-10
    below, above = tendon_force(EPS_TOE - d, EPS_TOE, K_LIN), tendon_force(EPS_TOE + d, EPS_TOE, K_LIN)
    assert below[0] == pytest.approx(above[0], abs=1e-9)
    assert below[1] == pytest.approx(above[1], rel=1e-6)
    # the returned slope is the derivative
    for eps in (0.3 * EPS_TOE, 0.9 * EPS_TOE, 1.2 * EPS0):
        fd = (tendon_force(eps + 1e-8, EPS_TOE, K_LIN)[0] - tendon_force(eps - 1e-8, EPS_TOE, K_LIN)[0]) / 2e-8
        assert tendon_force(eps, EPS_TOE, K_LIN)[1] == pytest.approx(fd, rel=1e-5)


def test_active_force_length_peaks_at_optimal_length():
    gamma = P.muscle.active_shape
    assert active_force_length(1.0, gamma) == 1.0
    assert active_force_length(1.0 + math.sqrt(gamma), gamma) == pytest.approx(math.exp(-1.0))
    assert active_force_length(0.8, gamma) == pytest.approx(active_force_length(1.2, gamma))


def test_passive_force_zero_below_optimal_and_one_at_passive_strain():
    k, e0m = P.muscle.passive_shape, P.muscle.passive_strain_at_max_force
    denom = math.expm1(k)
    assert passive_force_length(0.9, k, e0m, denom) == (0.0, 0.0)
    assert passive_force_length(1.0, k, e0m, denom)[0] == 0.0
    assert passive_force_length(1.0 + e0m, k, e0m, denom)[0] == pytest.approx(1.0)


@pytest.mark.parametrize("a", [0.01, 0.3, 1.0])
def test_force_velocity_inverse_fixed_points(a):
    f_l = 0.9
    # isometric at f_ce = a f_l; maximal shortening (0.25 + 0.75 a) at f_ce = 0
    assert fiber_velocity(a, f_l, a * f_l, AF, FLEN)[0] == pytest.approx(0.0, abs=1e-15)
    assert fiber_velocity(a, f_l, 0.0, AF, FLEN)[0] == pytest.approx(-(0.25 + 0.75 * a))


@pytest.mark.parametrize("a", [0.01, 0.3, 1.0])
def test_force_velocity_inverse_and_slope_continuous_at_band_edges(a):
    f_l = 0.8
    for edge in (0.0, 0.95 * FLEN * a * f_l):
        d = 1e-10 * max(edge, 1.0)
        lo, hi = fiber_velocity(a, f_l, edge - d, AF, FLEN), fiber_velocity(a, f_l, edge + d, AF, FLEN)
        assert lo[0] == pytest.approx(hi[0], abs=1e-7)
        assert lo[1] == pytest.approx(hi[1], rel=1e-6)
    # beyond the band the continuation is linear: equal slopes far out
    far = fiber_velocity(a, f_l, 3.0 * a * f_l, AF, FLEN)[1]
    assert far == pytest.approx(fiber_velocity(a, f_l, 0.96 * FLEN * a * f_l, AF, FLEN)[1])


@pytest.mark.parametrize("a", [0.05, 0.5, 1.0])
def test_force_velocity_inverse_inverts_thelens_forward_curve(a):
    # Thelen 2003 Eq. 6 solved for f_v at a normalized velocity v (in v_max units); inside the
    # band f_v < 0.95 Flen the inverse curve must return v exactly
    f_l = 1.0
    checked = 0
    for v in (-0.6, -0.2, -0.1, -0.01, 0.01, 0.05, 0.1, 0.3):
        vs = v / (0.25 + 0.75 * a)
        if v <= 0:
            fv = (1 + vs) / (1 - vs / AF)
        else:
            k = vs * (2 + 2 / AF) / (FLEN - 1)
            fv = (1 + FLEN * k) / (1 + k)
        if not 0.0 < fv < 0.95 * FLEN:
            continue  # outside the band the linear continuation takes over
        assert fiber_velocity(a, f_l, a * f_l * fv, AF, FLEN)[0] == pytest.approx(v, rel=1e-9, abs=1e-12)
        checked += 1
    assert checked >= 5


def _rise_time(u, a0, a1, rising):
    t1, t2 = P.muscle.activation_time_constant, P.muscle.deactivation_time_constant
    if rising:  # integral of t1 (0.5 + 1.5 a) / (u - a) da
        return t1 * ((0.5 + 1.5 * u) * math.log((u - a0) / (u - a1)) - 1.5 * (a1 - a0))
    # integral of t2 / ((a - u)(0.5 + 1.5 a)) da
    return t2 / (0.5 + 1.5 * u) * (math.log((a0 - u) / (a1 - u)) - math.log((0.5 + 1.5 * a0) / (0.5 + 1.5 * a1)))


@pytest.mark.parametrize(("u", "a0", "a1"), [(1.0, 0.01, 0.9), (0.6, 0.1, 0.5), (0.01, 1.0, 0.1), (0.2, 0.8, 0.3)])
def test_activation_step_response_matches_closed_form(u, a0, a1):
    t1, t2, amin = P.muscle.activation_time_constant, P.muscle.deactivation_time_constant, 0.01
    rising = u > a0
    h, a, t = 1e-6, a0, 0.0
    f = lambda x: activation_rate(u, x, t1, t2, amin)  # noqa: E731
    while (a < a1) if rising else (a > a1):
        k1 = f(a)
        k2 = f(a + 0.5 * h * k1)
        k3 = f(a + 0.5 * h * k2)
        k4 = f(a + h * k3)
        a_next = a + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if (a_next >= a1) if rising else (a_next <= a1):
            t += h * (a1 - a) / (a_next - a)
            break
        a, t = a_next, t + h
    assert t == pytest.approx(_rise_time(u, a0, a1, rising), rel=1e-5)


def test_activation_time_constants_at_the_limits():
    t1, t2 = P.muscle.activation_time_constant, P.muscle.deactivation_time_constant
    # rising from a = 0: tau = t1 * 0.5; falling from a = 1: tau = t2 / 2
    assert activation_rate(1.0, 0.0, t1, t2, 0.0) == pytest.approx(1.0 / (0.5 * t1))
    assert activation_rate(0.0, 1.0, t1, t2, 0.0) == pytest.approx(-1.0 / (t2 / 2.0))
    # u and a are clamped to [a_min, 1]
    assert activation_rate(-0.5, 0.01, t1, t2, 0.01) == 0.0
    assert activation_rate(1.7, 1.0, t1, t2, 0.01) == 0.0


def test_static_fiber_length_solves_equilibrium():
    p = P.packed
    for a in (0.01, 0.2, 1.0):
        for l_mt in (0.32, 0.328, 0.336):
            lce = static_fiber_length(a, l_mt, p, L.FLEXOR)
            l_norm = lce / P.flexor.optimal_fiber_length
            f_t = tendon_force((l_mt - lce) / P.flexor.tendon_slack_length - 1, EPS_TOE, K_LIN)[0]
            f_pe = passive_force_length(l_norm, P.muscle.passive_shape, P.muscle.passive_strain_at_max_force,
                                        math.expm1(P.muscle.passive_shape))[0]
            assert f_t == pytest.approx(a * active_force_length(l_norm, P.muscle.active_shape) + f_pe, abs=1e-12)
            assert np.isfinite(lce) and 0 < lce < l_mt - P.flexor.tendon_slack_length


def test_the_paths_shorten_the_flexor_and_lengthen_the_extensor_in_flexion_by_their_moment_arms():
    """d l_mt / d theta = -r for the flexor and +r for the extensor (MODEL.md section 2), each its own r."""
    plant = replace(P, flexor=replace(P.flexor, moment_arm=0.011), extensor=replace(P.extensor, moment_arm=0.009))
    p = plant.packed
    assert musculotendon_length_slope(p, L.FLEXOR) == -0.011 and musculotendon_length_slope(p, L.EXTENSOR) == 0.009
    assert musculotendon_length(0.31, p, L.FLEXOR) == pytest.approx(p[L.FLEXOR + L.L_MT0] - 0.011 * 0.31, abs=1e-15)
