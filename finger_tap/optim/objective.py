"""The optimal-control objective J(c) over the 30 linear-form coefficients, as a sum of squares.

x is the flat vector of linear-form coefficients, flexor then extensor
(``[A0, alpha_1..alpha_K, beta_1..beta_K]`` each). J = mu J1 + (1 - mu) J2
(dimensionless, MODEL.md section 6) is, with the simulator's trapezoid rule, exactly
the sum of squares of the residual vector

    r = [sqrt(mu w) a_f, sqrt(mu w) a_e, sqrt((1 - mu) w) (theta - theta_d) / A],

w the trapezoid weights over N tau_d. Costs come from the compiled
:class:`~finger_tap.optim.batch.BatchSimulator` (all members of a batch in parallel);
the gradient of J and the Jacobian of r are exact, the derivatives of the discrete
simulation itself (:class:`~finger_tap.optim.derivatives.TaskDerivatives`).
"""

from __future__ import annotations

import math
import threading

import numpy as np

from finger_tap.model import Plant, State
from finger_tap.optim.batch import BatchSimulator
from finger_tap.optim.derivatives import RecordingPass, TaskDerivatives
from finger_tap.optim.task import Task


class Cancelled(Exception):  # noqa: N818 (the name is the public contract)
    """The caller set the cancel event; the solve stopped between two objective batches."""


class Objective:
    """J, J1, J2, residuals and their exact derivatives for one task; counts simulations, honours a cancel event.

    Runs start from the task's start, or all from ``start`` (a re-plan from the state the
    finger is in), over the task's duration or a horizon [``start_time``, ``start_time`` +
    ``t_end``] of the motion (s). ``simulations`` counts forward runs: a batch of B costs B,
    a gradient or a Jacobian one (its recording pass; it costs 1.7-3.5 simulations' time,
    docs/OPTIMIZATION.md).
    """

    def __init__(self, plant: Plant, task: Task, cancel: threading.Event | None = None, *,
                 start: State | None = None, start_time: float = 0.0, t_end: float | None = None):
        self.plant = plant
        self.task = task
        self.simulator = BatchSimulator(plant, task, start, start_time, t_end)
        self.derivatives = TaskDerivatives.of(plant, task, start_time, t_end)
        self._x0 = None if start is None else np.array(start.array)
        self.n_coefficients = task.n_coefficients
        self.size = 2 * self.n_coefficients
        self.cancel = cancel
        self.simulations = 0
        self._lock = threading.Lock()
        #: Lowest excitation the optimizer uses: a_min (below it u acts as a_min; see feasibility).
        self.lower = plant.muscle.minimum_activation

    def _count(self, x: np.ndarray) -> np.ndarray:
        if self.cancel is not None and self.cancel.is_set():
            raise Cancelled("optimization cancelled")
        x = np.asarray(x, dtype=float).reshape(-1, self.size)
        with self._lock:  # the local stage's starts share the objective from two threads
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
        """(B, 3 (n + 1)) residual vectors of a batch x (B, 30) from the task's start; J = each row's sum of squares."""
        x = self._count(x)
        sim = self.simulator
        states = sim.states(x.reshape(-1, 2, self.n_coefficients))
        effort, tracking = self.derivatives.residual_weights
        return np.concatenate([states[:, :, 2] * effort, states[:, :, 3] * effort,
                               (states[:, :, 0] - sim.theta_d) * tracking], axis=1)

    def cost_and_gradient(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """J(x) and its exact gradient dJ/dx (30,) (recording and adjoint passes, under 2 simulations' time).

        From the task's start the gradient includes that start's dependence on u(0).
        """
        J, run = self.recorded_cost(x)
        return J, self.gradient(run)

    def recorded_cost(self, x: np.ndarray, cutoff: float = math.inf) -> tuple[float, RecordingPass]:
        """J(x) (30,) by the recording pass, whose record :meth:`gradient` turns into dJ/dx when asked; with a
        finite ``cutoff``, a pass whose J exceeds it may stop early and return a lower bound above it
        (:meth:`TaskDerivatives.record <finger_tap.optim.derivatives.TaskDerivatives.record>`)."""
        self._count(x)
        run = self.derivatives.record(np.asarray(x, dtype=float).reshape(2, -1), self._x0, cutoff)
        return run.cost, run

    def gradient(self, run: RecordingPass) -> np.ndarray:
        """dJ/dx (30,) at a point :meth:`recorded_cost` recorded (the adjoint pass: no simulation)."""
        return self.derivatives.gradient(run).gradient.ravel()

    def residuals_and_jacobian(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals r(x) (m,) and their exact Jacobian (m, 30) (tangent pass, about 3.3 simulations' time)."""
        self._count(x)
        return self.derivatives.residual_jacobian(np.asarray(x, dtype=float).reshape(2, -1), self._x0)
