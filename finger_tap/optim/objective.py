"""The optimal-control objective J(c) over the 30 linear-form coefficients, with batched gradients.

x is the flat vector of linear-form coefficients, flexor then extensor
(``[A0, alpha_1..alpha_K, beta_1..beta_K]`` each); J = mu J1 + (1 - mu) J2
(dimensionless, MODEL.md section 6). Every evaluation goes through
:class:`~finger_tap.model.BatchSimulator`, so a gradient by finite differences is
one compiled, parallel batch of 2K + 2 (forward) or 4K + 3 (central) simulations.
"""

from __future__ import annotations

import threading

import numpy as np

from finger_tap.model import BatchSimulator, Parameters

#: Finite-difference step on the coefficients (u is O(1), J is smooth at the fixed RK4 step).
FD_STEP = 1e-6


class Cancelled(Exception):  # noqa: N818 (the contract's name)
    """The caller set the cancel event; the solve stopped between two objective batches."""


class Objective:
    """J, J1, J2 and dJ/dx of one task, counting simulations and honouring a cancel event."""

    def __init__(self, params: Parameters, cancel: threading.Event | None = None):
        self.params = params
        self.simulator = BatchSimulator(params)
        self.n_coefficients = params.task.n_coefficients
        self.size = 2 * self.n_coefficients
        self.cancel = cancel
        self.simulations = 0

    def terms(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(J1, J2, J) arrays of a batch x (B, 30)."""
        if self.cancel is not None and self.cancel.is_set():
            raise Cancelled("optimization cancelled")
        x = np.asarray(x, dtype=float).reshape(-1, self.size)
        self.simulations += x.shape[0]
        return self.simulator.costs(x.reshape(-1, 2, self.n_coefficients))

    def costs(self, x: np.ndarray) -> np.ndarray:
        """J of a batch x (B, 30)."""
        return self.terms(x)[2]

    def cost(self, x: np.ndarray) -> float:
        """J of one coefficient vector (30,)."""
        return float(self.costs(x)[0])

    def cost_and_gradient(self, x: np.ndarray, central: bool = False) -> tuple[float, np.ndarray]:
        """J(x) and dJ/dx by forward (or central) differences, in one batch."""
        x = np.asarray(x, dtype=float).ravel()
        eye = FD_STEP * np.eye(self.size)
        if central:
            j = self.costs(np.vstack([x, x + eye, x - eye]))
            return float(j[0]), (j[1 : self.size + 1] - j[self.size + 1 :]) / (2.0 * FD_STEP)
        j = self.costs(np.vstack([x, x + eye]))
        return float(j[0]), (j[1:] - j[0]) / FD_STEP
