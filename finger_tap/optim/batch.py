"""Costs of many coefficient sets of one task in one compiled parallel call.

The excitation basis on the integrator's stage grid and theta_d on its step grid are
built once; each call maps (B, 2, 2K + 1) linear-form coefficients to (B,) arrays J1, J2
and J. Every set starts as the task starts (:meth:`Task.start_state`), or from one given
state; the horizon is the task's duration from t = 0, or any span [t0, t0 + T] of the
motion (a re-plan: excitation and theta_d sampled at t0 + t).
"""

from __future__ import annotations

import numpy as np

from finger_tap.model import Plant, State, TimeGrid
from finger_tap.model.excitation import fourier_basis
from finger_tap.model.simulation import _batch_costs, _batch_costs_from, _batch_states, _set_costs, _set_costs_from
from finger_tap.optim.task import Task


class BatchSimulator:
    """J1, J2, J and state trajectories of many coefficient sets for one plant and task.

    ``start`` (default: the task's start, which depends on u(0)) is the state every run
    starts from; ``start_time`` (s) is where on the motion the horizon begins, ``t_end``
    (s, default the task's duration) how long it is.
    """

    def __init__(self, plant: Plant, task: Task, start: State | None = None, start_time: float = 0.0,
                 t_end: float | None = None):
        self.plant = plant
        self.task = task
        self.start = start
        self.grid = TimeGrid.make(task.duration if t_end is None else float(t_end), plant.simulation.time_step)
        times = float(start_time) + self.grid.stage_times
        self.basis = fourier_basis(task.frequency, times, task.fourier_order)
        self.theta_d = task.desired_angle(times[::2])
        self._start = (float(task.desired_angle(start_time)), float(task.desired_velocity(start_time)))
        self._x0 = None if start is None else np.array(start.array)  # writable: one compiled signature

    def excitations(self, linear: np.ndarray) -> np.ndarray:
        """(B, 2n+1, 2) excitations on the stage grid for (B, 2, 2K+1) linear coefficients."""
        linear = np.asarray(linear, dtype=float).reshape(-1, 2, self.basis.shape[1])
        return np.ascontiguousarray(np.einsum("sk,bmk->bsm", self.basis, linear))

    def states(self, linear: np.ndarray) -> np.ndarray:
        """(B, n + 1, 6) states on the step grid for (B, 2, 2K+1) linear-form coefficients, from the task's start."""
        if self.start is not None:
            raise ValueError("states() runs from the task's start; this simulator has a fixed start state")
        return _batch_states(self.plant.packed, self.excitations(linear), self.grid.step, self.theta_d,
                             self.task.amplitude, *self._start)

    def costs(self, linear: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(J1, J2, J) arrays for (B, 2, 2K+1) (or (B, 2(2K+1))) linear-form coefficients."""
        linear = np.ascontiguousarray(np.asarray(linear, dtype=float).reshape(-1, 2, self.basis.shape[1]))
        p, grid = self.plant.packed, (self.grid.step, self.theta_d, self.task.amplitude)
        start = self._start if self._x0 is None else (self._x0,)
        one, batch = (_set_costs, _batch_costs) if self.start is None else (_set_costs_from, _batch_costs_from)
        if linear.shape[0] == 1:  # no thread pool for one set: waking it costs more than the run
            j1, j2 = (np.array([v]) for v in one(p, self.basis, linear[0], *grid, *start))
        else:
            res = batch(p, self.basis, linear, *grid, *start)
            j1, j2 = res[:, 0], res[:, 1]
        return j1, j2, self.task.cost(j1, j2)
