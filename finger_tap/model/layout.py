"""Index layout of the packed parameter array read by the compiled dynamics.

The compiled code takes one float64 array instead of Python objects (as MuJoCo
keeps ``mjModel`` flat): :func:`pack` builds it from a :class:`~finger_tap.model.plant.Plant`.
"""

from __future__ import annotations

import math

import numpy as np

# Finger
INERTIA, MASS, COM_DISTANCE, GRAVITY = 0, 1, 2, 3
# Per muscle: base index FLEXOR or EXTENSOR plus one of the offsets below
FLEXOR, EXTENSOR = 4, 10
F_MAX, L_OPT, L_SLACK, L_MT0, MOMENT_ARM, PATH_SIGN = 0, 1, 2, 3, 4, 5
# Shared Thelen constants
T_ACT, T_DEACT, A_MIN, V_MAX, EPS0, EPS0M, GAMMA, K_PE, AF, FLEN = range(16, 26)
# Derived constants, precomputed so the inner loop does not repeat them
EPS_TOE, K_LIN, PE_DENOM = 26, 27, 28
# Input, not a parameter: an external torque about the MCP joint, N m, flexion positive (0 in every packed plant;
# the live simulator holds a disturbance there in a copy of its own, finger_tap.loop.stepper)
EXTERNAL_TORQUE = 29
SIZE = 30

#: Tendon toe-region constants fixed by Thelen 2003 / OpenSim (not parameters).
K_TOE = 3.0
F_TOE = 0.33
#: f_toe / (exp(k_toe) - 1), the toe curve's scale.
TOE_SCALE = F_TOE / math.expm1(K_TOE)
#: Force-velocity: the inverse curve is used for 0 < f_ce < FV_EXTRAP * Flen a f_l (OpenSim default).
FV_EXTRAP = 0.95


def pack(p) -> np.ndarray:
    """Flatten a :class:`~finger_tap.model.plant.Plant` into the compiled layout."""
    out = np.zeros(SIZE)
    out[INERTIA] = p.finger.inertia
    out[MASS] = p.finger.mass
    out[COM_DISTANCE] = p.finger.com_distance
    out[GRAVITY] = p.finger.gravity
    # path sign: d l_mt / d theta = sign * moment_arm (flexor shortens in flexion)
    for base, m, sign in ((FLEXOR, p.flexor, -1.0), (EXTENSOR, p.extensor, 1.0)):
        out[base + F_MAX] = m.max_isometric_force
        out[base + L_OPT] = m.optimal_fiber_length
        out[base + L_SLACK] = m.tendon_slack_length
        out[base + L_MT0] = m.musculotendon_length_at_zero
        out[base + MOMENT_ARM] = m.moment_arm
        out[base + PATH_SIGN] = sign
    s = p.muscle
    out[T_ACT] = s.activation_time_constant
    out[T_DEACT] = s.deactivation_time_constant
    out[A_MIN] = s.minimum_activation
    out[V_MAX] = s.max_contraction_velocity
    out[EPS0] = s.tendon_strain_at_max_force
    out[EPS0M] = s.passive_strain_at_max_force
    out[GAMMA] = s.active_shape
    out[K_PE] = s.passive_shape
    out[AF] = s.force_velocity_shape
    out[FLEN] = s.max_lengthening_force
    out[EPS_TOE] = p.tendon_toe_strain
    out[K_LIN] = p.tendon_linear_stiffness
    out[PE_DENOM] = np.expm1(s.passive_shape)
    out[EXTERNAL_TORQUE] = 0.0
    return out
