"""Thelen 2003 Hill-type muscle with OpenSim 4.6 ``Thelen2003Muscle`` semantics.

All forces are normalized by F_max, lengths by the optimal fibre length L_opt
(``l``) or the tendon slack length (strain ``eps``). Compiled with numba; each
function is scalar so it inlines into the integrator loop and can be tested alone.
"""

from __future__ import annotations

import math

from numba import njit

from finger_tap.model import layout as L


@njit(cache=True, error_model="numpy")
def clamp_activation(a: float, a_min: float) -> float:
    """Activation (or excitation) clamped to [a_min, 1], as OpenSim does wherever it is used."""
    return min(max(a, a_min), 1.0)


@njit(cache=True, error_model="numpy")
def active_force_length(l_norm: float, gamma: float) -> float:
    """f_l = exp(-(l - 1)^2 / gamma); l = fibre length / L_opt."""
    return math.exp(-((l_norm - 1.0) ** 2) / gamma)


@njit(cache=True, error_model="numpy")
def passive_force_length(l_norm: float, k_pe: float, eps0m: float, denom: float):
    """f_pe = (exp(k_pe (l - 1) / eps0m) - 1) / denom for l > 1, else 0; denom = exp(k_pe) - 1.

    Returns (f_pe, d f_pe / d l).
    """
    if l_norm <= 1.0:
        return 0.0, 0.0
    g = k_pe / eps0m
    e = math.exp(g * (l_norm - 1.0))
    return (e - 1.0) / denom, g * e / denom


@njit(cache=True, error_model="numpy")
def tendon_force(strain: float, eps_toe: float, k_lin: float):
    """Normalized tendon force of engineering strain eps: 0, exponential toe, then linear.

    Returns (f_t, d f_t / d eps); C1 at eps_toe by the choice of eps_toe and k_lin.
    """
    if strain <= 0.0:
        return 0.0, 0.0
    if strain <= eps_toe:
        e = math.exp(L.K_TOE * strain / eps_toe)
        return L.TOE_SCALE * (e - 1.0), L.TOE_SCALE * L.K_TOE / eps_toe * e
    return k_lin * (strain - eps_toe) + L.F_TOE, k_lin


@njit(cache=True, error_model="numpy")
def fiber_velocity(a: float, f_l: float, f_ce: float, af: float, flen: float):
    """Normalized fibre velocity (dl/dt) / (v_max L_opt) from the inverse force-velocity curve.

    ``a`` is the clamped activation, ``f_l`` the active force-length factor, ``f_ce``
    the normalized active fibre force. Thelen 2003 Eqs. 6-7 on 0 < f_ce < 0.95 Flen a f_l;
    outside that band the curve continues linearly with the slope at the band edge
    (OpenSim's ``calcdlceN``), which removes the singularities at f_ce = 0 and Flen a f_l.
    Returns (v, dv / df_ce); v is negative when shortening.
    """
    afl = a * f_l
    scale = 0.25 + 0.75 * a
    lengthening_gain = (2.0 + 2.0 / af) / (flen - 1.0)
    edge = L.FV_EXTRAP * flen * afl
    inside = 0.0 < f_ce < edge
    if inside:
        f0 = f_ce
    elif f_ce <= 0.0:
        f0 = 0.0
    else:
        f0 = edge
    if f0 <= afl:  # shortening branch (Eq. 7, first case)
        b = afl + f0 / af
        db = 1.0 / af
    else:  # lengthening branch
        b = lengthening_gain * (afl * flen - f0)
        db = -lengthening_gain
    v0 = scale * (f0 - afl) / b
    slope = scale / b - scale * (f0 - afl) / (b * b) * db
    if inside:
        return v0, slope
    return v0 + slope * (f_ce - f0), slope


@njit(cache=True, error_model="numpy")
def activation_rate(u: float, a: float, t_act: float, t_deact: float, a_min: float) -> float:
    """da/dt = (u - a) / tau(u, a), tau = t1 (0.5 + 1.5 a) rising, t2 / (0.5 + 1.5 a) falling; 1/s."""
    u_c = clamp_activation(u, a_min)
    a_c = clamp_activation(a, a_min)
    a_hat = 0.5 + 1.5 * a_c
    if u_c > a_c:
        tau = t_act * a_hat
    else:
        tau = t_deact / a_hat
    return (u_c - a_c) / tau


@njit(cache=True, error_model="numpy")
def musculotendon_length(theta: float, p, base: int) -> float:
    """Path length l_mt(theta) = l_mt0 + sign r theta, m (flexor sign -1: shortens in flexion)."""
    return p[base + L.L_MT0] + p[base + L.PATH_SIGN] * p[base + L.MOMENT_ARM] * theta


@njit(cache=True, error_model="numpy")
def contraction(a: float, l_ce: float, l_mt: float, p, base: int):
    """Fibre velocity (m/s), normalized tendon force and fibre stiffness rate (1/s) of one muscle.

    Compliant-tendon equilibrium, zero pennation: f_t(eps) = a f_l f_v + f_pe, so the
    active fibre force is f_ce = f_t - f_pe and the velocity follows from the inverse
    force-velocity curve. The stiffness rate is -d v_ce / d l_ce through the force
    channel (v_max L_opt dv/df_ce (f_t'/l_s + f_pe'/L_opt)): the fibre's eigenvalue,
    the fastest mode of the model, which bounds the explicit step.
    """
    l_opt = p[base + L.L_OPT]
    l_s = p[base + L.L_SLACK]
    l_norm = l_ce / l_opt
    f_t, df_t = tendon_force((l_mt - l_ce) / l_s - 1.0, p[L.EPS_TOE], p[L.K_LIN])
    f_pe, df_pe = passive_force_length(l_norm, p[L.K_PE], p[L.EPS0M], p[L.PE_DENOM])
    f_l = active_force_length(l_norm, p[L.GAMMA])
    a_c = clamp_activation(a, p[L.A_MIN])
    v_norm, dv_df = fiber_velocity(a_c, f_l, f_t - f_pe, p[L.AF], p[L.FLEN])
    speed = p[L.V_MAX] * l_opt
    return v_norm * speed, f_t, speed * dv_df * (df_t / l_s + df_pe / l_opt)


@njit(cache=True, error_model="numpy")
def static_fiber_length(a: float, l_mt: float, p, base: int) -> float:
    """Fibre length (m) at static equilibrium f_t = a f_l + f_pe (v = 0) for path length l_mt.

    The residual falls monotonically in l_ce from positive (short fibre, stretched
    tendon) to negative at l_ce = l_mt - l_s (slack tendon), so bisection brackets
    the unique root; 80 halvings reach machine precision.
    """
    l_opt = p[base + L.L_OPT]
    l_s = p[base + L.L_SLACK]
    a_c = clamp_activation(a, p[L.A_MIN])
    lo = 1e-6 * l_opt
    hi = l_mt - l_s
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        l_norm = mid / l_opt
        residual = (
            tendon_force((l_mt - mid) / l_s - 1.0, p[L.EPS_TOE], p[L.K_LIN])[0]
            - a_c * active_force_length(l_norm, p[L.GAMMA])
            - passive_force_length(l_norm, p[L.K_PE], p[L.EPS0M], p[L.PE_DENOM])[0]
        )
        if residual > 0.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
