"""Thelen 2003 Hill-type muscle with OpenSim 4.6 ``Thelen2003Muscle`` semantics.

All forces are normalized by F_max, lengths by the optimal fibre length L_opt
(``l``) or the tendon slack length (strain ``eps``). Compiled with numba; each
function is scalar so it inlines into the integrator loop and can be tested alone.
Beside each curve the ``*_slope`` / ``*_partials`` function gives its exact partial
derivatives (for :mod:`finger_tap.model.sensitivity`); at a kink (clamp, branch switch)
they are the one-sided derivative of the branch the value's code takes. The partials evaluated
at every RK4 stage are compiled ``inline="always"`` (into the caller's numba IR): as calls,
which numba did not inline, their overhead was a fifth of the recording pass.
"""

from __future__ import annotations

import math

from numba import njit

from finger_tap.model import layout as L


@njit(cache=True, error_model="numpy")
def clamp_activation(a: float, a_min: float) -> float:
    """Activation (or excitation) clamped to [a_min, 1], as OpenSim does wherever it is used."""
    return min(max(a, a_min), 1.0)


@njit(cache=True, error_model="numpy", inline="always")
def clamp_activation_slope(a: float, a_min: float) -> float:
    """d clamp_activation / d a: 1 on [a_min, 1] (the value passes through), 0 where it is clamped."""
    return 1.0 if a_min <= a <= 1.0 else 0.0


@njit(cache=True, error_model="numpy")
def active_force_length(l_norm: float, gamma: float) -> float:
    """f_l = exp(-(l - 1)^2 / gamma); l = fibre length / L_opt."""
    return math.exp(-((l_norm - 1.0) ** 2) / gamma)


@njit(cache=True, error_model="numpy", inline="always")
def active_force_length_slope(l_norm: float, gamma: float, f_l: float) -> float:
    """d f_l / d l = -2 (l - 1) / gamma f_l, given f_l = active_force_length(l_norm, gamma)."""
    return -2.0 * (l_norm - 1.0) / gamma * f_l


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
def _force_velocity_anchor(afl: float, f_ce: float, flen: float):
    """Force f0 at which the inverse force-velocity curve is evaluated, d f0 / d(a f_l), and whether f_ce is inside.

    Inside the band 0 < f_ce < 0.95 Flen a f_l, f0 = f_ce; outside, the nearer band edge
    (0, or 0.95 Flen a f_l, which moves with a f_l), from which the curve continues linearly.
    """
    edge = L.FV_EXTRAP * flen * afl
    if 0.0 < f_ce < edge:
        return f_ce, 0.0, True
    if f_ce <= 0.0:
        return 0.0, 0.0, False
    return edge, L.FV_EXTRAP * flen, False


@njit(cache=True, error_model="numpy")
def _force_velocity_denominator(afl: float, f0: float, af: float, flen: float):
    """Denominator b of Thelen's inverse curve at force f0, and its slopes (db/df0, db/d(a f_l)).

    b is affine in f0 and a f_l on each branch: shortening (f0 <= a f_l) a f_l + f0/Af,
    lengthening (2 + 2/Af)(a f_l Flen - f0)/(Flen - 1).
    """
    if f0 <= afl:
        return afl + f0 / af, 1.0 / af, 1.0
    lengthening_gain = (2.0 + 2.0 / af) / (flen - 1.0)
    return lengthening_gain * (afl * flen - f0), -lengthening_gain, lengthening_gain * flen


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
    f0, _, inside = _force_velocity_anchor(afl, f_ce, flen)
    b, db, _ = _force_velocity_denominator(afl, f0, af, flen)
    v0 = scale * (f0 - afl) / b
    slope = scale / b - scale * (f0 - afl) / (b * b) * db
    if inside:
        return v0, slope
    return v0 + slope * (f_ce - f0), slope


@njit(cache=True, error_model="numpy", inline="always")
def fiber_velocity_partials(a: float, f_l: float, f_ce: float, v: float, af: float, flen: float):
    """(dv/da, dv/df_l) of :func:`fiber_velocity`, given its value v there (dv/df_ce it returns itself).

    v = (0.25 + 0.75 a) g(a f_l, f_ce) with g = (f0 - a f_l)/b on the band; outside it the
    linear continuation moves with its anchor, so dg/d(a f_l) gains the change of the edge
    slope (d slope/d(a f_l) + d slope/d f0 d f0/d(a f_l)) times the distance to the edge.
    """
    afl = a * f_l
    scale = 0.25 + 0.75 * a
    f0, df0, inside = _force_velocity_anchor(afl, f_ce, flen)
    b, b_f, b_q = _force_velocity_denominator(afl, f0, af, flen)
    n = f0 - afl
    g_q = -1.0 / b - n * b_q / (b * b)  # d g / d(a f_l) on the curve, f0 fixed
    if not inside:
        b3 = b * b * b
        slope_f = -2.0 * b_f * (b - n * b_f) / b3
        slope_q = (b_f - b_q) / (b * b) + 2.0 * n * b_f * b_q / b3
        g_q += (slope_q + slope_f * df0) * (f_ce - f0)
    return 0.75 * v / scale + scale * g_q * f_l, scale * g_q * a


@njit(cache=True, error_model="numpy")
def _activation_time_constant(u_c: float, a_c: float, t_act: float, t_deact: float):
    """tau (s) of the clamped excitation and activation, and d tau / d a_c (s).

    t1 (0.5 + 1.5 a) while activating (u > a), t2 / (0.5 + 1.5 a) otherwise.
    """
    a_hat = 0.5 + 1.5 * a_c
    if u_c > a_c:
        return t_act * a_hat, 1.5 * t_act
    tau = t_deact / a_hat
    return tau, -1.5 * tau / a_hat


@njit(cache=True, error_model="numpy")
def activation_rate(u: float, a: float, t_act: float, t_deact: float, a_min: float) -> float:
    """da/dt = (u - a) / tau(u, a), tau = t1 (0.5 + 1.5 a) rising, t2 / (0.5 + 1.5 a) falling; 1/s."""
    u_c = clamp_activation(u, a_min)
    a_c = clamp_activation(a, a_min)
    tau, _ = _activation_time_constant(u_c, a_c, t_act, t_deact)
    return (u_c - a_c) / tau


@njit(cache=True, error_model="numpy", inline="always")
def activation_rate_partials(u: float, a: float, t_act: float, t_deact: float, a_min: float):
    """(d rate / d u, d rate / d a) of :func:`activation_rate`, 1/s; the tau branch is the one taken at (u, a)."""
    u_c = clamp_activation(u, a_min)
    a_c = clamp_activation(a, a_min)
    tau, dtau = _activation_time_constant(u_c, a_c, t_act, t_deact)
    rate = (u_c - a_c) / tau
    return clamp_activation_slope(u, a_min) / tau, -clamp_activation_slope(a, a_min) * (1.0 + rate * dtau) / tau


@njit(cache=True, error_model="numpy")
def musculotendon_length_slope(p, base: int) -> float:
    """d l_mt / d theta = sign r, m/rad (flexor sign -1: shortens in flexion)."""
    return p[base + L.PATH_SIGN] * p[base + L.MOMENT_ARM]


@njit(cache=True, error_model="numpy")
def musculotendon_length(theta: float, p, base: int) -> float:
    """Path length l_mt(theta) = l_mt0 + sign r theta, m (flexor sign -1: shortens in flexion)."""
    return p[base + L.L_MT0] + musculotendon_length_slope(p, base) * theta


@njit(cache=True, error_model="numpy")
def _fiber_forces(a: float, l_ce: float, l_mt: float, p, base: int):
    """Curve values of one muscle: (l, f_t, d f_t/d eps, f_pe, d f_pe/d l, f_l, clamped a), all normalized."""
    l_norm = l_ce / p[base + L.L_OPT]
    f_t, df_t = tendon_force((l_mt - l_ce) / p[base + L.L_SLACK] - 1.0, p[L.EPS_TOE], p[L.K_LIN])
    f_pe, df_pe = passive_force_length(l_norm, p[L.K_PE], p[L.EPS0M], p[L.PE_DENOM])
    f_l = active_force_length(l_norm, p[L.GAMMA])
    return l_norm, f_t, df_t, f_pe, df_pe, f_l, clamp_activation(a, p[L.A_MIN])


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
    _, f_t, df_t, f_pe, df_pe, f_l, a_c = _fiber_forces(a, l_ce, l_mt, p, base)
    v_norm, dv_df = fiber_velocity(a_c, f_l, f_t - f_pe, p[L.AF], p[L.FLEN])
    speed = p[L.V_MAX] * l_opt
    return v_norm * speed, f_t, speed * dv_df * (df_t / l_s + df_pe / l_opt)


@njit(cache=True, error_model="numpy", inline="always")
def contraction_with_partials(a: float, l_ce: float, l_mt: float, p, base: int):
    """:func:`contraction`'s three outputs (the same numbers) and their partials, from one evaluation of the curves.

    Returns (v (m/s), f_t, stiffness rate (1/s), dv/da (m/s), dv/dl_ce (1/s), dv/dl_mt (1/s),
    df_t/dl_mt (1/m)); the tendon strain depends on l_mt - l_ce only, so df_t/dl_ce = -df_t/dl_mt.
    """
    l_opt = p[base + L.L_OPT]
    l_s = p[base + L.L_SLACK]
    l_norm, f_t, df_t, f_pe, df_pe, f_l, a_c = _fiber_forces(a, l_ce, l_mt, p, base)
    f_ce = f_t - f_pe
    v_norm, dv_df = fiber_velocity(a_c, f_l, f_ce, p[L.AF], p[L.FLEN])
    dv_da, dv_dfl = fiber_velocity_partials(a_c, f_l, f_ce, v_norm, p[L.AF], p[L.FLEN])
    speed = p[L.V_MAX] * l_opt
    dft_dlmt = df_t / l_s
    dfl_dlce = active_force_length_slope(l_norm, p[L.GAMMA], f_l) / l_opt
    dv_dlce = speed * (dv_dfl * dfl_dlce - dv_df * (dft_dlmt + df_pe / l_opt))
    return (v_norm * speed, f_t, speed * dv_df * (df_t / l_s + df_pe / l_opt),
            speed * dv_da * clamp_activation_slope(a, p[L.A_MIN]), dv_dlce, speed * dv_df * dft_dlmt, dft_dlmt)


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


@njit(cache=True, error_model="numpy")
def static_fiber_length_slope(a: float, l_mt: float, l_ce: float, p, base: int) -> float:
    """d l_ce / d a (m) of :func:`static_fiber_length` at its root l_ce, by the implicit function theorem.

    The residual R = f_t - a_c f_l - f_pe vanishes there, so dl_ce/da = -(dR/da) / (dR/dl_ce)
    with dR/da = -f_l (times the clamp's slope) and dR/dl_ce = -f_t'/l_s - (a_c f_l' + f_pe')/L_opt.
    """
    l_norm, _, df_t, _, df_pe, f_l, a_c = _fiber_forces(a, l_ce, l_mt, p, base)
    dfl = active_force_length_slope(l_norm, p[L.GAMMA], f_l)
    dres_dlce = -df_t / p[base + L.L_SLACK] - (a_c * dfl + df_pe) / p[base + L.L_OPT]
    return clamp_activation_slope(a, p[L.A_MIN]) * f_l / dres_dlce
