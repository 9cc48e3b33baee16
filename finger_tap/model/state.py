"""The finger's state: MCP angle and velocity, and each muscle's activation and fibre length.

:class:`State` names the six entries; its ``array`` (6,) is the storage the compiled
kernels read and write, in :data:`STATE_NAMES` order. Every start of a motion is explicit:
:func:`static_start` puts the finger at a given angle and velocity with the activations of
a given excitation and the fibres in static equilibrium (MODEL.md section 6); a task's own
start (on its desired motion) is :meth:`finger_tap.optim.task.Task.start_state`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit

from finger_tap.contract import STATE_NAMES
from finger_tap.model import layout as L
from finger_tap.model.muscle import clamp_activation, musculotendon_length, static_fiber_length
from finger_tap.model.plant import Plant

#: Units of the state entries, in storage order.
STATE_UNITS = ("rad", "rad/s", "", "", "m", "m")
#: Accepted range of each entry of a start state given by a user (a file, the command line), in storage order:
#: the MCP angle and velocity about ten times what tapping reaches, activations and fibre lengths physical.
STATE_RANGES = ((-math.pi / 2, math.pi / 2), (-100.0, 100.0), (0.0, 1.0), (0.0, 1.0), (1e-3, 1.0), (1e-3, 1.0))
THETA, OMEGA, A_FLEXOR, A_EXTENSOR, LCE_FLEXOR, LCE_EXTENSOR = range(6)
SIZE = len(STATE_NAMES)


@dataclass(frozen=True, eq=False)
class State:
    """theta (rad, flexion positive), omega (rad/s), activations and fibre lengths (m) of flexor, extensor."""

    array: np.ndarray  #: (6,) float64 in STATE_NAMES order

    def __post_init__(self) -> None:
        array = np.array(self.array, dtype=float).reshape(SIZE)
        array.setflags(write=False)
        object.__setattr__(self, "array", array)

    @classmethod
    def of(cls, theta: float, omega: float, activation: Sequence[float], fiber_length: Sequence[float]) -> State:
        """From named parts; ``activation`` and ``fiber_length`` are (flexor, extensor)."""
        return cls(np.array([theta, omega, activation[0], activation[1], fiber_length[0], fiber_length[1]]))

    @property
    def theta(self) -> float:
        """MCP angle, rad."""
        return float(self.array[THETA])

    @property
    def omega(self) -> float:
        """MCP angular velocity, rad/s."""
        return float(self.array[OMEGA])

    @property
    def activation(self) -> np.ndarray:
        """(flexor, extensor) activations."""
        return self.array[A_FLEXOR : A_EXTENSOR + 1]

    @property
    def fiber_length(self) -> np.ndarray:
        """(flexor, extensor) fibre lengths, m."""
        return self.array[LCE_FLEXOR : LCE_EXTENSOR + 1]

    def is_finite(self) -> bool:
        """Whether every entry is a finite number."""
        return bool(np.all(np.isfinite(self.array)))

    def as_dict(self) -> dict[str, float]:
        """``{name: value}`` in STATE_NAMES order."""
        return dict(zip(STATE_NAMES, self.array.tolist(), strict=True))

    def __repr__(self) -> str:
        return "State(" + ", ".join(f"{k}={v:.6g}" for k, v in self.as_dict().items()) + ")"


def static_start(plant: Plant, theta: float, omega: float, excitation: Sequence[float]) -> State:
    """The finger at ``theta`` (rad), ``omega`` (rad/s), activations = the excitation (u_f, u_e) clamped to
    [a_min, 1], fibres in static tendon-fibre equilibrium (v = 0)."""
    return State(_static_start(plant.packed, float(theta), float(omega), float(excitation[0]),
                               float(excitation[1])))


@njit(cache=True, error_model="numpy")
def _static_start(p, theta, omega, u_f, u_e):
    a_f = clamp_activation(u_f, p[L.A_MIN])
    a_e = clamp_activation(u_e, p[L.A_MIN])
    l_f = static_fiber_length(a_f, musculotendon_length(theta, p, L.FLEXOR), p, L.FLEXOR)
    l_e = static_fiber_length(a_e, musculotendon_length(theta, p, L.EXTENSOR), p, L.EXTENSOR)
    return np.array([theta, omega, a_f, a_e, l_f, l_e])
