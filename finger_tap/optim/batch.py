"""Costs of many coefficient sets of one task in one compiled parallel call.

The excitation basis on the integrator's stage grid and theta_d on its step grid are
built once; each call maps (B, 2, 2K + 1) linear-form coefficients to (B,) arrays J1, J2
and J, every set started as the task starts (:meth:`Task.start_state`).
"""

from __future__ import annotations

import numpy as np

from finger_tap.model import Plant, TimeGrid
from finger_tap.model.excitation import fourier_basis
from finger_tap.model.simulation import _batch_costs, _batch_states, _set_costs
from finger_tap.optim.task import Task


class BatchSimulator:
    """J1, J2, J and state trajectories of many coefficient sets for one plant and task."""

    def __init__(self, plant: Plant, task: Task):
        self.plant = plant
        self.task = task
        self.grid = TimeGrid.make(task.duration, plant.simulation.time_step)
        self.basis = fourier_basis(task.frequency, self.grid.stage_times, task.fourier_order)
        self.theta_d = task.desired_angle(self.grid.stage_times[::2])
        self._start = (float(task.desired_angle(0.0)), float(task.desired_velocity(0.0)))

    def excitations(self, linear: np.ndarray) -> np.ndarray:
        """(B, 2n+1, 2) excitations on the stage grid for (B, 2, 2K+1) linear coefficients."""
        linear = np.asarray(linear, dtype=float).reshape(-1, 2, self.basis.shape[1])
        return np.ascontiguousarray(np.einsum("sk,bmk->bsm", self.basis, linear))

    def states(self, linear: np.ndarray) -> np.ndarray:
        """(B, n + 1, 6) states on the step grid for (B, 2, 2K+1) linear-form coefficients."""
        return _batch_states(self.plant.packed, self.excitations(linear), self.grid.step, self.theta_d,
                             self.task.amplitude, *self._start)

    def costs(self, linear: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(J1, J2, J) arrays for (B, 2, 2K+1) (or (B, 2(2K+1))) linear-form coefficients."""
        linear = np.ascontiguousarray(np.asarray(linear, dtype=float).reshape(-1, 2, self.basis.shape[1]))
        scored = (self.grid.step, self.theta_d, self.task.amplitude, *self._start)
        if linear.shape[0] == 1:  # no thread pool for one set: waking it costs more than the run
            j1, j2 = (np.array([v]) for v in _set_costs(self.plant.packed, self.basis, linear[0], *scored))
        else:
            res = _batch_costs(self.plant.packed, self.basis, linear, *scored)
            j1, j2 = res[:, 0], res[:, 1]
        return j1, j2, self.task.cost(j1, j2)
