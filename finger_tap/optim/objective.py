"""The optimal-control objective J(c) over the 30 linear-form coefficients, as a sum of squares.

x is the flat vector of linear-form coefficients, flexor then extensor
(``[A0, alpha_1..alpha_K, beta_1..beta_K]`` each). J = mu J1 + (1 - mu) J2
(dimensionless, MODEL.md section 6) is, with the simulator's trapezoid rule, exactly
the sum of squares of the residual vector

    r = [sqrt(mu w) a_f, sqrt(mu w) a_e, sqrt((1 - mu) w) (theta - theta_d) / A],

w the trapezoid weights over N tau_d. Costs come from the compiled
:class:`~finger_tap.optim.batch.BatchSimulator`; residuals from the same compiled RK4
integrator, all members of a batch in parallel, so a finite-difference Jacobian or
gradient is one batch of 2K + 2 (forward) or 4K + 3 (central) simulations.
"""

from __future__ import annotations

import threading

import numpy as np

from finger_tap.model import Plant
from finger_tap.optim.batch import BatchSimulator
from finger_tap.optim.task import Task

#: Finite-difference step on the coefficients (u is O(1); J is smooth at the fixed RK4 step).
FD_STEP = 1e-6


class Cancelled(Exception):  # noqa: N818 (the name is the public contract)
    """The caller set the cancel event; the solve stopped between two objective batches."""


class Objective:
    """J, J1, J2, residuals and derivatives of one task; counts simulations, honours a cancel event."""

    def __init__(self, plant: Plant, task: Task, cancel: threading.Event | None = None):
        self.plant = plant
        self.task = task
        self.simulator = BatchSimulator(plant, task)
        self.n_coefficients = task.n_coefficients
        self.size = 2 * self.n_coefficients
        self.cancel = cancel
        self.simulations = 0
        #: Lowest excitation the optimizer uses: a_min (below it u acts as a_min; see feasibility).
        self.lower = plant.muscle.minimum_activation
        grid = self.simulator.grid
        weights = np.full(grid.n_steps + 1, grid.step / grid.t_end)
        weights[[0, -1]] *= 0.5
        mu = task.effort_weight
        self._effort_weight = np.sqrt(mu * weights)
        self._tracking_weight = np.sqrt((1.0 - mu) * weights) / task.amplitude

    def _count(self, x: np.ndarray) -> np.ndarray:
        if self.cancel is not None and self.cancel.is_set():
            raise Cancelled("optimization cancelled")
        x = np.asarray(x, dtype=float).reshape(-1, self.size)
        self.simulations += x.shape[0]
        return x

    def terms(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(J1, J2, J) arrays of a batch x (B, 30)."""
        x = self._count(x)
        return self.simulator.costs(x.reshape(-1, 2, self.n_coefficients))

    def costs(self, x: np.ndarray) -> np.ndarray:
        """J of a batch x (B, 30)."""
        return self.terms(x)[2]

    def cost(self, x: np.ndarray) -> float:
        """J of one coefficient vector (30,)."""
        return float(self.costs(x)[0])

    def residuals(self, x: np.ndarray) -> np.ndarray:
        """(B, 3 (n + 1)) residual vectors of a batch x (B, 30); J = sum of squares of each row."""
        x = self._count(x)
        sim = self.simulator
        states = sim.states(x.reshape(-1, 2, self.n_coefficients))
        return np.concatenate([
            states[:, :, 2] * self._effort_weight,
            states[:, :, 3] * self._effort_weight,
            (states[:, :, 0] - sim.theta_d) * self._tracking_weight,
        ], axis=1)

    def residuals_and_jacobian(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals r(x) (m,) and their central-difference Jacobian (m, 30), in one batch."""
        x = np.asarray(x, dtype=float).ravel()
        eye = FD_STEP * np.eye(self.size)
        r = self.residuals(np.vstack([x, x + eye, x - eye]))
        return r[0], (r[1 : self.size + 1] - r[self.size + 1 :]).T / (2.0 * FD_STEP)

    def cost_and_directional_gradient(self, x: np.ndarray, directions: np.ndarray, central: bool = False,
                                      step: float = FD_STEP, cost: float | None = None) -> tuple[float, np.ndarray]:
        """J(x) and the differences of J along the columns d_i of ``directions``: dJ/dz for x = x0 + S z.

        Forward, (J(x + h d_i) - J(x)) / h, 2K + 2 simulations; or central,
        (J(x + h d_i) - J(x - h d_i)) / 2h, 4K + 3; h = ``step``. The Gauss-Newton scaling
        makes J's curvature about 1 only along its stiff directions; along its flattest ones
        the true curvature is far larger (the a_min clamp, large residuals), so the local
        stage uses a much smaller step than FD_STEP (:data:`finger_tap.optim.local.DIRECTION_STEP`).
        ``cost``, J(x) if already known, leaves x out of the forward batch (an even batch of 2K
        splits evenly over two cores).
        """
        x = np.asarray(x, dtype=float).ravel()
        steps = step * np.asarray(directions).T
        if central:
            j = self.costs(np.vstack([x, x + steps, x - steps]))
            n = steps.shape[0]
            return float(j[0]), (j[1 : n + 1] - j[n + 1 :]) / (2.0 * step)
        if cost is not None:
            return float(cost), (self.costs(x + steps) - cost) / step
        j = self.costs(np.vstack([x, x + steps]))
        return float(j[0]), (j[1:] - j[0]) / step

    def cost_and_gradient(self, x: np.ndarray, central: bool = False) -> tuple[float, np.ndarray]:
        """J(x) and dJ/dx by forward (or central) differences of J, in one batch (along the coefficient axes)."""
        return self.cost_and_directional_gradient(x, np.eye(self.size), central=central)

