"""Feed-forward initial guess: inverse dynamics of the desired motion, muscle by muscle.

The Thelen model is invertible along a prescribed motion: the joint torque the
muscles must supply, I theta_d'' - m g d cos(theta_d), is split to the flexor or
the extensor by its sign (no co-contraction; the idle muscle keeps a_min F_max);
each tendon force gives the tendon strain (inverse tendon curve), hence the fibre
length and velocity; the force-velocity curve then gives the activation a(t), and
inverting the activation dynamics gives the excitation u = a + tau(a) a'. The
result is fitted to the Fourier basis by least squares and made feasible.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from finger_tap.model import Excitation, Plant
from finger_tap.model import layout as L
from finger_tap.model.excitation import fourier_basis
from finger_tap.model.muscle import active_force_length, fiber_velocity, passive_force_length
from finger_tap.optim.feasibility import repair
from finger_tap.optim.task import Task

#: Samples per period of the inverse-dynamics signals.
SAMPLES = 512


def feedforward_guess(plant: Plant, task: Task) -> Excitation:
    """The inverse-dynamics excitation of ``task``, feasible, in linear form inside an Excitation."""
    f = task.frequency
    w = 2.0 * math.pi * f
    t = np.arange(SAMPLES) / (SAMPLES * f)
    theta = task.desired_angle(t)
    theta_ddot = -w * w * theta
    fg = plant.finger
    torque = fg.inertia * theta_ddot - fg.mass * fg.gravity * fg.com_distance * np.cos(theta)
    # Torque beyond what the idle forces a_min F_max already give, sent to one muscle by its sign.
    idle_f = plant.muscle.minimum_activation * plant.flexor.max_isometric_force
    idle_e = plant.muscle.minimum_activation * plant.extensor.max_isometric_force
    r_f, r_e = plant.flexor.moment_arm, plant.extensor.moment_arm
    net = torque - r_f * idle_f + r_e * idle_e
    force_f = idle_f + np.maximum(net, 0.0) / r_f
    force_e = idle_e + np.maximum(-net, 0.0) / r_e
    excitation = np.column_stack([
        _excitation(plant, L.FLEXOR, force_f, theta, t),
        _excitation(plant, L.EXTENSOR, force_e, theta, t),
    ])
    basis = fourier_basis(f, t, task.fourier_order)
    linear, *_ = np.linalg.lstsq(basis, excitation, rcond=None)
    return Excitation.from_linear(f, repair(linear.T, task.fourier_order, plant.muscle.minimum_activation),
                                  task.amplitude)


def _excitation(plant: Plant, base: int, force: np.ndarray, theta: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Excitation u(t) that makes one muscle deliver ``force`` (N) along the path of ``theta`` (rad)."""
    p = plant.packed
    f_t = force / p[base + L.F_MAX]
    strain = _tendon_strain(f_t, p[L.EPS_TOE], p[L.K_LIN])
    l_mt = p[base + L.L_MT0] + p[base + L.PATH_SIGN] * p[base + L.MOMENT_ARM] * theta
    l_ce = l_mt - p[base + L.L_SLACK] * (1.0 + strain)
    dt = t[1] - t[0]
    v_ce = (np.roll(l_ce, -1) - np.roll(l_ce, 1)) / (2.0 * dt)
    a = _activation(p, base, f_t, l_ce, v_ce)
    a_dot = (np.roll(a, -1) - np.roll(a, 1)) / (2.0 * dt)
    a_hat = 0.5 + 1.5 * a
    tau = np.where(a_dot > 0.0, p[L.T_ACT] * a_hat, p[L.T_DEACT] / a_hat)
    return np.clip(a + tau * a_dot, 0.0, 1.0)


def _tendon_strain(f_t: np.ndarray, eps_toe: float, k_lin: float) -> np.ndarray:
    """Inverse of the tendon force-strain curve (toe exponential, then linear)."""
    toe = eps_toe / L.K_TOE * np.log1p(np.maximum(f_t, 0.0) / L.TOE_SCALE)
    return np.where(f_t <= L.F_TOE, toe, eps_toe + (f_t - L.F_TOE) / k_lin)


@njit(cache=True)
def _activation(p, base, f_t, l_ce, v_ce):
    """Activation in [a_min, 1] whose fibre velocity at force f_t matches v_ce (bisection; v falls with a)."""
    out = np.empty(f_t.size)
    l_opt = p[base + L.L_OPT]
    for i in range(f_t.size):
        l_norm = l_ce[i] / l_opt
        f_l = active_force_length(l_norm, p[L.GAMMA])
        f_ce = f_t[i] - passive_force_length(l_norm, p[L.K_PE], p[L.EPS0M], p[L.PE_DENOM])[0]
        target = v_ce[i] / (p[L.V_MAX] * l_opt)
        lo, hi = p[L.A_MIN], 1.0
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            if fiber_velocity(mid, f_l, f_ce, p[L.AF], p[L.FLEN])[0] > target:
                lo = mid
            else:
                hi = mid
        out[i] = 0.5 * (lo + hi)
    return out
