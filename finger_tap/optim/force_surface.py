"""Force-length-velocity surface of the Thelen 2003 fibre at full activation (the paper's Fig. 6).

The model states the force-velocity law inversely (velocity from force,
:func:`finger_tap.model.muscle.fiber_velocity`); the surface needs force from
velocity, so each point solves fiber_velocity(a, f_l, f_ce) = v for f_ce by
bisection (v rises monotonically with f_ce). The total normalized fibre force is
f_ce + f_pe.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from finger_tap.model import Plant
from finger_tap.model.muscle import active_force_length, fiber_velocity, passive_force_length


@dataclass(frozen=True)
class ForceSurface:
    """Normalized fibre force over normalized length and velocity."""

    length: np.ndarray  #: l_ce / L_opt, (n_l,)
    velocity: np.ndarray  #: v_ce / (v_max L_opt), negative shortening, (n_v,)
    active: np.ndarray  #: a f_l f_v, (n_v, n_l)
    total: np.ndarray  #: active + passive, (n_v, n_l)
    activation: float  #: a


@njit(cache=True, error_model="numpy")
def _surface(lengths, velocities, a, gamma, k_pe, eps0m, denom, af, flen):
    active = np.empty((velocities.size, lengths.size))
    total = np.empty((velocities.size, lengths.size))
    for j in range(lengths.size):
        f_l = active_force_length(lengths[j], gamma)
        f_pe = passive_force_length(lengths[j], k_pe, eps0m, denom)[0]
        for i in range(velocities.size):
            lo, hi = -1.0, 2.0 * flen
            for _ in range(80):
                mid = 0.5 * (lo + hi)
                if fiber_velocity(a, f_l, mid, af, flen)[0] < velocities[i]:
                    lo = mid
                else:
                    hi = mid
            f_ce = max(0.5 * (lo + hi), 0.0)
            active[i, j] = f_ce
            total[i, j] = f_ce + f_pe
    return active, total


def force_surface(plant: Plant, activation: float = 1.0, lengths: np.ndarray | None = None,
                  velocities: np.ndarray | None = None) -> ForceSurface:
    """The surface at ``activation`` on normalized lengths (default 0.5-1.6) and velocities (default -1 to 1)."""
    m = plant.muscle
    lengths = np.linspace(0.5, 1.6, 45) if lengths is None else np.asarray(lengths, dtype=float)
    velocities = np.linspace(-1.0, 1.0, 41) if velocities is None else np.asarray(velocities, dtype=float)
    active, total = _surface(lengths, velocities, float(activation), m.active_shape, m.passive_shape,
                             m.passive_strain_at_max_force, float(np.expm1(m.passive_shape)),
                             m.force_velocity_shape, m.max_lengthening_force)
    return ForceSurface(lengths, velocities, active, total, float(activation))
