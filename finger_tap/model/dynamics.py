"""Equations of motion of the finger and its two muscles, and the compiled RK4 step.

State x = (theta [rad], omega [rad/s], a_flexor, a_extensor, l_ce_flexor [m],
l_ce_extensor [m]) as in :mod:`finger_tap.model.state`, passed as six scalars so the
step inlines; inputs are the two excitations u in [0, 1]. One step function
serves the offline simulator, the batched optimizer and the simulator node.
"""

from __future__ import annotations

import math

from numba import njit

from finger_tap.model import layout as L
from finger_tap.model.muscle import (
    activation_rate,
    activation_rate_partials,
    contraction,
    contraction_with_partials,
    musculotendon_length,
    musculotendon_length_slope,
)

#: Largest |lambda h| allowed per RK4 (sub)step; RK4's real stability limit is 2.785.
STABLE_LAMBDA_H = 2.0
#: At most this many substeps per step (bounds the cost of wildly stiff states).
MAX_SUBSTEPS = 256


@njit(cache=True, error_model="numpy")
def joint_torque(f_t_flexor: float, f_t_extensor: float, p) -> float:
    """Net muscle torque about the MCP joint, N m: r_f F_f - r_e F_e (flexion positive)."""
    tau_f = -p[L.FLEXOR + L.PATH_SIGN] * p[L.FLEXOR + L.MOMENT_ARM] * p[L.FLEXOR + L.F_MAX] * f_t_flexor
    tau_e = -p[L.EXTENSOR + L.PATH_SIGN] * p[L.EXTENSOR + L.MOMENT_ARM] * p[L.EXTENSOR + L.F_MAX] * f_t_extensor
    return tau_f + tau_e


@njit(cache=True, error_model="numpy")
def derivatives(theta, omega, a_f, a_e, l_f, l_e, u_f, u_e, p):
    """Time derivative of the state, plus the fastest fibre eigenvalue magnitude (1/s).

    I theta'' = m g d cos(theta) + r_f F_f - r_e F_e + tau_ext (tau_ext: ``p[EXTERNAL_TORQUE]``, N m, 0 but in
    the live simulator's disturbances); activation and fibre dynamics per muscle.
    """
    v_f, ft_f, stiff_f = contraction(a_f, l_f, musculotendon_length(theta, p, L.FLEXOR), p, L.FLEXOR)
    v_e, ft_e, stiff_e = contraction(a_e, l_e, musculotendon_length(theta, p, L.EXTENSOR), p, L.EXTENSOR)
    gravity = p[L.MASS] * p[L.GRAVITY] * p[L.COM_DISTANCE] * math.cos(theta)
    alpha = (gravity + joint_torque(ft_f, ft_e, p) + p[L.EXTERNAL_TORQUE]) / p[L.INERTIA]
    da_f = activation_rate(u_f, a_f, p[L.T_ACT], p[L.T_DEACT], p[L.A_MIN])
    da_e = activation_rate(u_e, a_e, p[L.T_ACT], p[L.T_DEACT], p[L.A_MIN])
    return omega, alpha, da_f, da_e, v_f, v_e, max(stiff_f, stiff_e)


@njit(cache=True, error_model="numpy", inline="always")
def _muscle_with_partials(theta, a, l_ce, u, p, base):
    """One muscle's terms of :func:`derivatives` and its partials in the state Jacobian, from one evaluation
    of its curves: (v (m/s), f_t, stiffness rate (1/s), a_dot (1/s), dtau/dtheta (N m/rad), dtau/dl_ce (N),
    d a_dot/da (1/s), d a_dot/du (1/s), dv/dtheta (m/s/rad), dv/da (m/s), dv/dl_ce (1/s)); tau is its joint
    torque."""
    v, f_t, stiff, dv_da, dv_dlce, dv_dlmt, dft_dlmt = contraction_with_partials(
        a, l_ce, musculotendon_length(theta, p, base), p, base)
    dlmt_dtheta = musculotendon_length_slope(p, base)
    # the joint torque is linear in the tendon forces: its partials are the torques of unit forces
    unit = joint_torque(1.0, 0.0, p) if base == L.FLEXOR else joint_torque(0.0, 1.0, p)
    rate = activation_rate(u, a, p[L.T_ACT], p[L.T_DEACT], p[L.A_MIN])
    drate_du, drate_da = activation_rate_partials(u, a, p[L.T_ACT], p[L.T_DEACT], p[L.A_MIN])
    return (v, f_t, stiff, rate, unit * dft_dlmt * dlmt_dtheta, -unit * dft_dlmt, drate_da, drate_du,
            dv_dlmt * dlmt_dtheta, dv_da, dv_dlce)


@njit(cache=True, error_model="numpy")
def derivatives_with_partials(theta, omega, a_f, a_e, l_f, l_e, u_f, u_e, p):
    """:func:`derivatives` (its 7 entries, the same numbers) followed by the 13 nonzero partials of the
    state derivative (omega' = alpha, a' = rate, l_ce' = v), SI units, from one evaluation of the curves.

    The partials, entries 7 to 19: (dalpha/dtheta, dalpha/dl_f, dalpha/dl_e, da_f'/da_f, da_f'/du_f,
    da_e'/da_e, da_e'/du_e, dv_f/dtheta, dv_f/da_f, dv_f/dl_f, dv_e/dtheta, dv_e/da_e, dv_e/dl_e);
    the only other nonzero one is dtheta'/domega = 1. (Sharing the curves makes the recording pass of
    :mod:`~finger_tap.model.sensitivity` cost under one simulation instead of 2.1: docs/OPTIMIZATION.md.)
    """
    v_f, ft_f, stiff_f, da_f, tq_f, tl_f, ra_f, ru_f, vt_f, va_f, vl_f = _muscle_with_partials(
        theta, a_f, l_f, u_f, p, L.FLEXOR)
    v_e, ft_e, stiff_e, da_e, tq_e, tl_e, ra_e, ru_e, vt_e, va_e, vl_e = _muscle_with_partials(
        theta, a_e, l_e, u_e, p, L.EXTENSOR)
    inertia = p[L.INERTIA]
    gravity = p[L.MASS] * p[L.GRAVITY] * p[L.COM_DISTANCE] * math.cos(theta)
    alpha = (gravity + joint_torque(ft_f, ft_e, p) + p[L.EXTERNAL_TORQUE]) / inertia
    dgravity = -p[L.MASS] * p[L.GRAVITY] * p[L.COM_DISTANCE] * math.sin(theta)
    return (omega, alpha, da_f, da_e, v_f, v_e, max(stiff_f, stiff_e),
            (dgravity + tq_f + tq_e) / inertia, tl_f / inertia, tl_e / inertia, ra_f, ru_f, ra_e, ru_e,
            vt_f, va_f, vl_f, vt_e, va_e, vl_e)


@njit(cache=True, error_model="numpy", inline="always")  # inlined: a call returning the stage tuples cost 9 %
def rk4_stages(deriv, x0, x1, x2, x3, x4, x5, k1, ufm, uem, uf1, ue1, h, p):
    """Stages 2 to 4 of classical RK4 from the first stage k1: (X2, k2, X3, k3, X4, k4).

    X_i is the state at which stage i evaluates ``deriv`` (:func:`derivatives`, or
    :func:`derivatives_with_partials`, whose first six entries are the same), k_i its result;
    the excitations are (ufm, uem) at stages 2 and 3, (uf1, ue1) at stage 4.
    """
    hh = 0.5 * h
    X2 = (x0 + hh * k1[0], x1 + hh * k1[1], x2 + hh * k1[2], x3 + hh * k1[3], x4 + hh * k1[4], x5 + hh * k1[5])
    k2 = deriv(X2[0], X2[1], X2[2], X2[3], X2[4], X2[5], ufm, uem, p)
    X3 = (x0 + hh * k2[0], x1 + hh * k2[1], x2 + hh * k2[2], x3 + hh * k2[3], x4 + hh * k2[4], x5 + hh * k2[5])
    k3 = deriv(X3[0], X3[1], X3[2], X3[3], X3[4], X3[5], ufm, uem, p)
    X4 = (x0 + h * k3[0], x1 + h * k3[1], x2 + h * k3[2], x3 + h * k3[3], x4 + h * k3[4], x5 + h * k3[5])
    k4 = deriv(X4[0], X4[1], X4[2], X4[3], X4[4], X4[5], uf1, ue1, p)
    return X2, k2, X3, k3, X4, k4


@njit(cache=True, error_model="numpy")
def rk4_combine(x0, x1, x2, x3, x4, x5, k1, k2, k3, k4, h):
    """The RK4 update x + h/6 (k1 + 2 k2 + 2 k3 + k4)."""
    w = h / 6.0
    return (
        x0 + w * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
        x1 + w * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
        x2 + w * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
        x3 + w * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
        x4 + w * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]),
        x5 + w * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]),
    )


@njit(cache=True, error_model="numpy")
def _rk4(x0, x1, x2, x3, x4, x5, k1, ufm, uem, uf1, ue1, h, p):
    """Classical RK4 step from a precomputed first stage k1."""
    _, k2, _, k3, _, k4 = rk4_stages(derivatives, x0, x1, x2, x3, x4, x5, k1, ufm, uem, uf1, ue1, h, p)
    return rk4_combine(x0, x1, x2, x3, x4, x5, k1, k2, k3, k4, h)


@njit(cache=True, error_model="numpy")
def _quadratic(y0, ym, y1, s):
    """Quadratic through (0, y0), (1/2, ym), (1, y1) at s in [0, 1]."""
    return y0 + s * (-3.0 * y0 + 4.0 * ym - y1) + s * s * (2.0 * y0 - 4.0 * ym + 2.0 * y1)


@njit(cache=True, error_model="numpy")
def quadratic_weights(s):
    """d _quadratic / d(y0, ym, y1) at s: the Lagrange weights (1 - 3s + 2s^2, 4s - 4s^2, 2s^2 - s)."""
    return 1.0 - 3.0 * s + 2.0 * s * s, 4.0 * s - 4.0 * s * s, 2.0 * s * s - s


@njit(cache=True, error_model="numpy")
def substep_count(stiffness, h):
    """RK4 substeps for a step of h (s) starting where the fibre eigenvalue is ``stiffness`` (1/s).

    The fewest equal substeps keeping |lambda h| within :data:`STABLE_LAMBDA_H`, at most
    :data:`MAX_SUBSTEPS`; 1 also for NaN (left to the caller to notice).
    """
    m = math.ceil(stiffness * h / STABLE_LAMBDA_H)
    if not m > 1:
        return 1
    return min(m, MAX_SUBSTEPS)


@njit(cache=True, error_model="numpy")
def substep_fractions(i, m):
    """Start, middle and end of substep i of m as fractions of the step."""
    return i / m, (i + 0.5) / m, (i + 1.0) / m


@njit(cache=True, error_model="numpy")
def rk4_step(x0, x1, x2, x3, x4, x5, uf0, ue0, ufm, uem, uf1, ue1, h, p):
    """Advance the state by h (s) with classical RK4, subdividing where the state is stiff.

    Excitations are sampled at the start (uf0, ue0), the middle (ufm, uem) and the end
    (uf1, ue1) of the step; pass one value three times for a zero-order hold. When the
    fibre eigenvalue at the start would put |lambda h| beyond :data:`STABLE_LAMBDA_H`
    (states far from tapping, e.g. a slack tendon on a stretched fibre), the step is
    split into equal substeps (:func:`substep_count`) with the excitation interpolated
    quadratically; on tapping trajectories (|lambda| < 3e3 1/s) one step of 0.5 ms is taken as is.
    """
    k1 = derivatives(x0, x1, x2, x3, x4, x5, uf0, ue0, p)
    m = substep_count(k1[6], h)
    if m == 1:
        return _rk4(x0, x1, x2, x3, x4, x5, k1, ufm, uem, uf1, ue1, h, p)
    hs = h / m
    for i in range(m):
        s0, sm, s1 = substep_fractions(i, m)
        if i > 0:
            k1 = derivatives(x0, x1, x2, x3, x4, x5,
                             _quadratic(uf0, ufm, uf1, s0), _quadratic(ue0, uem, ue1, s0), p)
        x0, x1, x2, x3, x4, x5 = _rk4(
            x0, x1, x2, x3, x4, x5, k1,
            _quadratic(uf0, ufm, uf1, sm), _quadratic(ue0, uem, ue1, sm),
            _quadratic(uf0, ufm, uf1, s1), _quadratic(ue0, uem, ue1, s1),
            hs, p,
        )
    return x0, x1, x2, x3, x4, x5
