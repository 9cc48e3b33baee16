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
from finger_tap.model.muscle import activation_rate, contraction, musculotendon_length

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

    I theta'' = m g d cos(theta) + r_f F_f - r_e F_e; activation and fibre dynamics per muscle.
    """
    v_f, ft_f, stiff_f = contraction(a_f, l_f, musculotendon_length(theta, p, L.FLEXOR), p, L.FLEXOR)
    v_e, ft_e, stiff_e = contraction(a_e, l_e, musculotendon_length(theta, p, L.EXTENSOR), p, L.EXTENSOR)
    gravity = p[L.MASS] * p[L.GRAVITY] * p[L.COM_DISTANCE] * math.cos(theta)
    alpha = (gravity + joint_torque(ft_f, ft_e, p)) / p[L.INERTIA]
    da_f = activation_rate(u_f, a_f, p[L.T_ACT], p[L.T_DEACT], p[L.A_MIN])
    da_e = activation_rate(u_e, a_e, p[L.T_ACT], p[L.T_DEACT], p[L.A_MIN])
    return omega, alpha, da_f, da_e, v_f, v_e, max(stiff_f, stiff_e)


@njit(cache=True, error_model="numpy")
def _rk4(x0, x1, x2, x3, x4, x5, k1, uf0, ue0, ufm, uem, uf1, ue1, h, p):
    """Classical RK4 step from a precomputed first stage k1."""
    hh = 0.5 * h
    k2 = derivatives(x0 + hh * k1[0], x1 + hh * k1[1], x2 + hh * k1[2], x3 + hh * k1[3],
                     x4 + hh * k1[4], x5 + hh * k1[5], ufm, uem, p)
    k3 = derivatives(x0 + hh * k2[0], x1 + hh * k2[1], x2 + hh * k2[2], x3 + hh * k2[3],
                     x4 + hh * k2[4], x5 + hh * k2[5], ufm, uem, p)
    k4 = derivatives(x0 + h * k3[0], x1 + h * k3[1], x2 + h * k3[2], x3 + h * k3[3],
                     x4 + h * k3[4], x5 + h * k3[5], uf1, ue1, p)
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
def _quadratic(y0, ym, y1, s):
    """Quadratic through (0, y0), (1/2, ym), (1, y1) at s in [0, 1]."""
    return y0 + s * (-3.0 * y0 + 4.0 * ym - y1) + s * s * (2.0 * y0 - 4.0 * ym + 2.0 * y1)


@njit(cache=True, error_model="numpy")
def rk4_step(x0, x1, x2, x3, x4, x5, uf0, ue0, ufm, uem, uf1, ue1, h, p):
    """Advance the state by h (s) with classical RK4, subdividing where the state is stiff.

    Excitations are sampled at the start (uf0, ue0), the middle (ufm, uem) and the end
    (uf1, ue1) of the step; pass one value three times for a zero-order hold. When the
    fibre eigenvalue at the start would put |lambda h| beyond :data:`STABLE_LAMBDA_H`
    (states far from tapping, e.g. a slack tendon on a stretched fibre), the step is
    split into equal substeps with the excitation interpolated quadratically; on
    tapping trajectories (|lambda| < 3e3 1/s) one step of 0.5 ms is taken as is.
    """
    k1 = derivatives(x0, x1, x2, x3, x4, x5, uf0, ue0, p)
    m = math.ceil(k1[6] * h / STABLE_LAMBDA_H)
    if not m > 1:  # also for NaN: leave it to the caller to notice
        return _rk4(x0, x1, x2, x3, x4, x5, k1, uf0, ue0, ufm, uem, uf1, ue1, h, p)
    m = min(m, MAX_SUBSTEPS)
    hs = h / m
    for i in range(m):
        s0 = i / m
        sm = (i + 0.5) / m
        s1 = (i + 1.0) / m
        if i > 0:
            k1 = derivatives(x0, x1, x2, x3, x4, x5,
                             _quadratic(uf0, ufm, uf1, s0), _quadratic(ue0, uem, ue1, s0), p)
        x0, x1, x2, x3, x4, x5 = _rk4(
            x0, x1, x2, x3, x4, x5, k1,
            _quadratic(uf0, ufm, uf1, s0), _quadratic(ue0, uem, ue1, s0),
            _quadratic(uf0, ufm, uf1, sm), _quadratic(ue0, uem, ue1, sm),
            _quadratic(uf0, ufm, uf1, s1), _quadratic(ue0, uem, ue1, s1),
            hs, p,
        )
    return x0, x1, x2, x3, x4, x5
