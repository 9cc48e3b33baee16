"""Equations of motion of the finger and its two muscles, and the compiled RK4 step.

State x = (theta [rad], omega [rad/s], a_flexor, a_extensor, l_ce_flexor [m],
l_ce_extensor [m]); inputs are the two excitations u in [0, 1]. One step function
serves the offline simulator, the batched optimizer and the simulator node.
"""

from __future__ import annotations

import math

from numba import njit

from finger_tap.model import layout as L
from finger_tap.model.muscle import activation_rate, contraction, musculotendon_length

#: Names of the state entries, in order.
STATE_NAMES = ("theta", "omega", "a_flexor", "a_extensor", "lce_flexor", "lce_extensor")


@njit(cache=True)
def joint_torque(f_t_flexor: float, f_t_extensor: float, p) -> float:
    """Net muscle torque about the MCP joint, N m: r_f F_f - r_e F_e (flexion positive)."""
    tau_f = -p[L.FLEXOR + L.PATH_SIGN] * p[L.FLEXOR + L.MOMENT_ARM] * p[L.FLEXOR + L.F_MAX] * f_t_flexor
    tau_e = -p[L.EXTENSOR + L.PATH_SIGN] * p[L.EXTENSOR + L.MOMENT_ARM] * p[L.EXTENSOR + L.F_MAX] * f_t_extensor
    return tau_f + tau_e


@njit(cache=True)
def derivatives(theta, omega, a_f, a_e, l_f, l_e, u_f, u_e, p):
    """Time derivative of the state: I theta'' = m g d cos(theta) + r_f F_f - r_e F_e, plus muscles."""
    v_f, ft_f = contraction(a_f, l_f, musculotendon_length(theta, p, L.FLEXOR), p, L.FLEXOR)
    v_e, ft_e = contraction(a_e, l_e, musculotendon_length(theta, p, L.EXTENSOR), p, L.EXTENSOR)
    gravity = p[L.MASS] * p[L.GRAVITY] * p[L.COM_DISTANCE] * math.cos(theta)
    alpha = (gravity + joint_torque(ft_f, ft_e, p)) / p[L.INERTIA]
    da_f = activation_rate(u_f, a_f, p[L.T_ACT], p[L.T_DEACT], p[L.A_MIN])
    da_e = activation_rate(u_e, a_e, p[L.T_ACT], p[L.T_DEACT], p[L.A_MIN])
    return omega, alpha, da_f, da_e, v_f, v_e


@njit(cache=True)
def rk4_step(x0, x1, x2, x3, x4, x5, uf0, ue0, ufm, uem, uf1, ue1, h, p):
    """One classical RK4 step of length h (s).

    Excitations are sampled at the start (uf0, ue0), the middle (ufm, uem) and the
    end (uf1, ue1) of the step; pass the same value three times for a zero-order hold.
    """
    k1 = derivatives(x0, x1, x2, x3, x4, x5, uf0, ue0, p)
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
