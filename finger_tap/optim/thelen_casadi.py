"""Symbolic CasADi twin of :mod:`finger_tap.model.muscle` and ``dynamics.derivatives``, for collocation.

Direct collocation needs the model's equations as expressions that CasADi can
differentiate exactly (first and second derivatives, by automatic differentiation).
Each function below mirrors the numba function of the same name formula by formula:
the same clamps, the same branches decided by the same comparisons (``if_else``
where numba has ``if``), the same constants from the packed parameter array ``p``
(:mod:`finger_tap.model.layout`). The numba functions also return derivatives
written by hand; here AD gives them. ``test/test_thelen_casadi.py`` checks every
curve and its derivative against the numba one on dense grids, on both sides of
every branch. Normalizations as there: forces by F_max, fibre lengths by L_opt,
velocities by v_max L_opt; ``p`` is a NumPy array, inputs may be CasADi SX/MX or floats.
"""

from __future__ import annotations

import casadi as ca

from finger_tap.model import layout as L


def clamp_activation(a, a_min):
    """Activation (or excitation) clamped to [a_min, 1] (mirrors ``muscle.clamp_activation``)."""
    return ca.fmin(ca.fmax(a, a_min), 1.0)


def active_force_length(l_norm, gamma):
    """f_l = exp(-(l - 1)^2 / gamma) (mirrors ``muscle.active_force_length``)."""
    return ca.exp(-((l_norm - 1.0) ** 2) / gamma)


def passive_force_length(l_norm, k_pe, eps0m, denom):
    """f_pe = (exp(k_pe (l - 1) / eps0m) - 1) / denom for l > 1, else 0 (mirrors ``muscle.passive_force_length``)."""
    g = k_pe / eps0m
    e = ca.exp(g * (l_norm - 1.0))
    return ca.if_else(l_norm <= 1.0, 0.0, (e - 1.0) / denom)


def tendon_force(strain, eps_toe, k_lin):
    """Normalized tendon force: 0 when slack, exponential toe, then linear (mirrors ``muscle.tendon_force``)."""
    e = ca.exp(L.K_TOE * strain / eps_toe)
    toe = L.TOE_SCALE * (e - 1.0)
    linear = k_lin * (strain - eps_toe) + L.F_TOE
    return ca.if_else(strain <= 0.0, 0.0, ca.if_else(strain <= eps_toe, toe, linear))


def fiber_velocity(a, f_l, f_ce, af, flen):
    """Normalized fibre velocity from the inverse force-velocity curve (mirrors ``muscle.fiber_velocity``).

    Thelen's curve on 0 < f_ce < 0.95 Flen a f_l, continued linearly with the slope at
    the band edge outside it (OpenSim's ``calcdlceN``).
    """
    afl = a * f_l
    scale = 0.25 + 0.75 * a
    lengthening_gain = (2.0 + 2.0 / af) / (flen - 1.0)
    edge = L.FV_EXTRAP * flen * afl
    inside = ca.logic_and(0.0 < f_ce, f_ce < edge)
    f0 = ca.if_else(inside, f_ce, ca.if_else(f_ce <= 0.0, 0.0, edge))
    shortening = f0 <= afl  # Eq. 7, first case
    b = ca.if_else(shortening, afl + f0 / af, lengthening_gain * (afl * flen - f0))
    db = ca.if_else(shortening, 1.0 / af, -lengthening_gain)
    v0 = scale * (f0 - afl) / b
    slope = scale / b - scale * (f0 - afl) / (b * b) * db
    return ca.if_else(inside, v0, v0 + slope * (f_ce - f0))


def activation_rate(u, a, t_act, t_deact, a_min):
    """da/dt, 1/s: (u - a) / tau, tau = t1 (0.5 + 1.5 a) rising, t2 / (0.5 + 1.5 a) falling (mirrors numba)."""
    u_c = clamp_activation(u, a_min)
    a_c = clamp_activation(a, a_min)
    a_hat = 0.5 + 1.5 * a_c
    tau = ca.if_else(u_c > a_c, t_act * a_hat, t_deact / a_hat)
    return (u_c - a_c) / tau


def musculotendon_length(theta, p, base: int):
    """Path length l_mt(theta) = l_mt0 + sign r theta, m (mirrors ``muscle.musculotendon_length``)."""
    return p[base + L.L_MT0] + p[base + L.PATH_SIGN] * p[base + L.MOMENT_ARM] * theta


def contraction(a, l_ce, l_mt, p, base: int):
    """Fibre velocity (m/s) and normalized tendon force of one muscle (mirrors ``muscle.contraction``).

    Compliant-tendon equilibrium, zero pennation: f_ce = f_t - f_pe, velocity from the
    inverse force-velocity curve. (The numba version's stiffness rate serves the
    explicit integrator's step control; an implicit scheme does not need it.)
    """
    l_opt = p[base + L.L_OPT]
    l_s = p[base + L.L_SLACK]
    l_norm = l_ce / l_opt
    f_t = tendon_force((l_mt - l_ce) / l_s - 1.0, p[L.EPS_TOE], p[L.K_LIN])
    f_pe = passive_force_length(l_norm, p[L.K_PE], p[L.EPS0M], p[L.PE_DENOM])
    f_l = active_force_length(l_norm, p[L.GAMMA])
    a_c = clamp_activation(a, p[L.A_MIN])
    v_norm = fiber_velocity(a_c, f_l, f_t - f_pe, p[L.AF], p[L.FLEN])
    return v_norm * (p[L.V_MAX] * l_opt), f_t


def static_residual(a, l_ce, l_mt, p, base: int):
    """f_t - a f_l - f_pe at fibre length l_ce (m): zero at static equilibrium (v = 0).

    The residual whose root ``muscle.static_fiber_length`` finds by bisection.
    """
    l_opt = p[base + L.L_OPT]
    l_norm = l_ce / l_opt
    a_c = clamp_activation(a, p[L.A_MIN])
    return (
        tendon_force((l_mt - l_ce) / p[base + L.L_SLACK] - 1.0, p[L.EPS_TOE], p[L.K_LIN])
        - a_c * active_force_length(l_norm, p[L.GAMMA])
        - passive_force_length(l_norm, p[L.K_PE], p[L.EPS0M], p[L.PE_DENOM])
    )


def joint_torque(f_t_flexor, f_t_extensor, p):
    """Net muscle torque about the MCP joint, N m: r_f F_f - r_e F_e (mirrors ``dynamics.joint_torque``)."""
    tau_f = -p[L.FLEXOR + L.PATH_SIGN] * p[L.FLEXOR + L.MOMENT_ARM] * p[L.FLEXOR + L.F_MAX] * f_t_flexor
    tau_e = -p[L.EXTENSOR + L.PATH_SIGN] * p[L.EXTENSOR + L.MOMENT_ARM] * p[L.EXTENSOR + L.F_MAX] * f_t_extensor
    return tau_f + tau_e


def state_rates(x, activation_rates, p):
    """Time derivative (6,) of the state x = (theta, omega, a_f, a_e, l_f, l_e) for given da/dt of each muscle.

    The finger and fibre parts of ``dynamics.derivatives``:
    I theta'' = m g d cos(theta) + r_f F_f - r_e F_e, fibre velocities from the muscles.
    """
    theta, omega, a_f, a_e, l_f, l_e = (x[i] for i in range(6))
    v_f, ft_f = contraction(a_f, l_f, musculotendon_length(theta, p, L.FLEXOR), p, L.FLEXOR)
    v_e, ft_e = contraction(a_e, l_e, musculotendon_length(theta, p, L.EXTENSOR), p, L.EXTENSOR)
    gravity = p[L.MASS] * p[L.GRAVITY] * p[L.COM_DISTANCE] * ca.cos(theta)
    alpha = (gravity + joint_torque(ft_f, ft_e, p)) / p[L.INERTIA]
    return ca.vertcat(omega, alpha, activation_rates[0], activation_rates[1], v_f, v_e)


def rates_function(p) -> ca.Function:
    """CasADi Function ``f(x[6], r[2]) -> x_dot[6]`` of :func:`state_rates` for packed parameters p (SX graph)."""
    x = ca.SX.sym("x", 6)
    r = ca.SX.sym("r", 2)
    return ca.Function("state_rates", [x, r], [state_rates(x, r, p)], ["x", "r"], ["x_dot"])
