"""Exact derivatives of one task's J, residuals and end state, from the model's sensitivity kernels.

The compiled passes (:mod:`finger_tap.model.sensitivity`) differentiate the simulator's own
discrete RK4 scheme; this class puts a task around them: its grid, theta_d, the cost
J = mu J1 + (1 - mu) J2, the Gauss-Newton residuals of :class:`~finger_tap.optim.objective.Objective`
and the task's start. A horizon may start at any time t0 of the motion (a re-plan from the
state the finger is in, :mod:`finger_tap.optim.replan`): the excitation and theta_d are then
sampled at t0 + t.

Coefficients are the linear form (2, 2K+1), rows flexor, extensor (:mod:`finger_tap.model.excitation`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from finger_tap.model import Plant, TimeGrid
from finger_tap.model.excitation import fourier_basis
from finger_tap.model.sensitivity import N_COSTS, _adjoint, _record, _tangent, start_sensitivity
from finger_tap.model.state import _static_start
from finger_tap.optim.task import Task


@dataclass(frozen=True, eq=False)
class CostGradient:
    """J1, J2, J and their exact derivatives at one coefficient set; coefficient arrays (2, 2K+1)."""

    effort: float  #: J1, mean of a_f^2 + a_e^2
    tracking: float  #: J2, mean of ((theta - theta_d) / A)^2
    cost: float  #: J = mu J1 + (1 - mu) J2
    d_effort: np.ndarray  #: dJ1/dc, rows flexor, extensor (start included when it is the default one)
    d_tracking: np.ndarray  #: dJ2/dc
    gradient: np.ndarray  #: dJ/dc
    d_effort_start: np.ndarray  #: dJ1/dx0 (6,), per unit of each state entry (SI)
    d_tracking_start: np.ndarray  #: dJ2/dx0 (6,)
    gradient_start: np.ndarray  #: dJ/dx0 (6,)
    end_state: np.ndarray  #: x(t_end) (6,)


@dataclass(frozen=True, eq=False)
class RecordingPass:
    """One recording pass at a coefficient set: J1, J2, the states and what the linear passes read.

    Made by :meth:`TaskDerivatives.record`; :meth:`TaskDerivatives.gradient` runs the adjoint
    over it only when asked (a line search evaluates far more points than it takes gradients at).
    """

    effort: float  #: J1
    tracking: float  #: J2
    cost: float  #: J = mu J1 + (1 - mu) J2
    start_jacobian: np.ndarray = field(repr=False)  #: d x0 / dc (6, 2 (2K+1)); zero for an explicit start
    states: np.ndarray = field(repr=False)  #: (n+1, 6) on the step grid
    partials: np.ndarray = field(repr=False)  #: stage Jacobians (4 sum(m), 13)
    substeps: np.ndarray = field(repr=False)  #: RK4 substeps per step (n,), fewer if the pass was cut off

    @property
    def complete(self) -> bool:
        """Whether the pass ran to the horizon's end (else it stopped at its cutoff, and its J are partial sums)."""
        return self.substeps.size == self.states.shape[0] - 1


@dataclass(frozen=True, eq=False)
class EndStateJacobian:
    """The state at the grid's end and its Jacobians: the one-period map when the grid spans a period."""

    state: np.ndarray  #: x(t_end) (6,)
    d_start: np.ndarray  #: dx(t_end)/dx0 (6, 6) (the monodromy matrix over a period)
    d_coefficients: np.ndarray | None  #: dx(t_end)/dc (6, 2 (2K+1)), start held fixed (None if not asked for)
    run: RecordingPass = field(repr=False)  #: the recording pass from x0 the tangent pass ran over (J1, J2, J)


class TaskDerivatives:
    """Exact J1, J2 gradients, Gauss-Newton residual Jacobian and end-state Jacobian on one fixed-step grid.

    ``packed`` is :attr:`Plant.packed`, ``step`` the RK4 step (s), ``basis`` the Fourier
    design matrix on the stage grid (2n+1, 2K+1), ``theta_d`` the desired angle on the step
    grid (n+1,) rad, ``amplitude`` (rad) scales the tracking error, ``effort_weight`` is mu.
    Without an explicit start state x0 (6,) a run starts from the static start at
    ``theta0`` (rad), ``omega0`` (rad/s) with a = clamp(u(0)) and fibres in static
    equilibrium, and its coefficient derivatives include that start's dependence on u(0).
    :meth:`of` builds all this from a plant and a task.
    """

    def __init__(self, packed: np.ndarray, step: float, basis: np.ndarray, theta_d: np.ndarray, amplitude: float,
                 effort_weight: float, theta0: float, omega0: float):
        self.packed = np.ascontiguousarray(packed, dtype=float)
        self.step = float(step)
        self.basis = np.ascontiguousarray(basis, dtype=float)
        self.theta_d = np.ascontiguousarray(theta_d, dtype=float)
        self.amplitude = float(amplitude)
        self.effort_weight = float(effort_weight)
        self.theta0 = float(theta0)
        self.omega0 = float(omega0)
        self.n_steps = (self.basis.shape[0] - 1) // 2
        self.size = 2 * self.basis.shape[1]
        weights = np.full(self.n_steps + 1, 1.0 / self.n_steps)
        weights[[0, -1]] *= 0.5
        #: sqrt-weights of the residuals (a_f and a_e, then theta - theta_d), as Objective.residuals
        self.residual_weights = (np.sqrt(self.effort_weight * weights),
                                 np.sqrt((1.0 - self.effort_weight) * weights) / self.amplitude)

    @classmethod
    def of(cls, plant: Plant, task: Task, start_time: float = 0.0, t_end: float | None = None) -> TaskDerivatives:
        """The derivatives of ``task`` on ``plant``'s grid over [start_time, start_time + t_end] of the motion.

        ``t_end`` defaults to the task's duration (s); the default start is the task's own
        (on theta_d at ``start_time``, s), as :meth:`Task.start_state` at 0.
        """
        grid = TimeGrid.make(task.duration if t_end is None else float(t_end), plant.simulation.time_step)
        times = float(start_time) + grid.stage_times
        return cls(plant.packed, grid.step, fourier_basis(task.frequency, times, task.fourier_order),
                   task.desired_angle(times[::2]), task.amplitude, task.effort_weight,
                   float(task.desired_angle(start_time)), float(task.desired_velocity(start_time)))

    def excitations(self, linear: np.ndarray) -> np.ndarray:
        """u (2n+1, 2) on the stage grid of coefficients (2, 2K+1) or (2 (2K+1),)."""
        return np.ascontiguousarray(self.basis @ np.asarray(linear, dtype=float).reshape(2, -1).T)

    def start(self, linear: np.ndarray, u: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The default start x0 (6,) of a coefficient set and d x0 / dc (6, 2 (2K+1)); ``u``: its
        :meth:`excitations`, if already computed."""
        u0 = (self.excitations(linear) if u is None else u)[0]
        x0 = _static_start(self.packed, self.theta0, self.omega0, u0[0], u0[1])
        return x0, np.kron(start_sensitivity(self.packed, x0, u0[0], u0[1]), self.basis[0])

    def record(self, linear: np.ndarray, x0: np.ndarray | None = None, cutoff: float = math.inf) -> RecordingPass:
        """One recording pass at coefficients (2, 2K+1) from x0 (6,) or the default start: J1, J2, J
        (the simulator's numbers) and what :meth:`gradient` needs.

        With a finite ``cutoff`` the pass stops once J so far exceeds it (a line-search trial whose J only
        has to be known to be above a threshold): the result is then not :attr:`RecordingPass.complete`,
        its J a lower bound above ``cutoff``.
        """
        u = self.excitations(linear)
        if x0 is None:
            x0, dx0 = self.start(linear, u)
        else:
            x0, dx0 = np.ascontiguousarray(x0, dtype=float).reshape(6), np.zeros((6, self.size))
        states = np.empty((self.n_steps + 1, 6))
        mu = self.effort_weight
        j1, j2, partials, substeps = _record(self.packed, u, self.step, x0, self.theta_d, self.amplitude, states,
                                             mu, float(cutoff))
        return RecordingPass(j1, j2, mu * j1 + (1.0 - mu) * j2, dx0, states, partials, substeps)

    def cost_gradient(self, linear: np.ndarray, x0: np.ndarray | None = None) -> CostGradient:
        """J1, J2, J and their gradients in the coefficients (2, 2K+1) and the start state, by the adjoint pass."""
        return self.gradient(self.record(linear, x0))

    def gradient(self, run: RecordingPass) -> CostGradient:
        """J1, J2, J and their gradients at a recorded coefficient set, by the adjoint pass over ``run``."""
        if not run.complete:
            raise ValueError("the gradient of a recording pass cut off before the horizon's end")
        lam, ubar = _adjoint(run.partials, run.substeps, self.step, run.states, self.theta_d, self.amplitude)
        n_coef = self.basis.shape[1]
        # dJ/dc = basis' dJ/du per muscle, plus the start's dependence on u(0)
        d = (self.basis.T @ ubar.reshape(ubar.shape[0], -1)).reshape(n_coef, 2, N_COSTS).transpose(2, 1, 0)
        d = d + (run.start_jacobian.T @ lam).T.reshape(N_COSTS, 2, n_coef)
        mu = self.effort_weight
        return CostGradient(
            effort=run.effort, tracking=run.tracking, cost=run.cost,
            d_effort=d[0], d_tracking=d[1], gradient=mu * d[0] + (1.0 - mu) * d[1],
            d_effort_start=lam[:, 0].copy(), d_tracking_start=lam[:, 1].copy(),
            gradient_start=mu * lam[:, 0] + (1.0 - mu) * lam[:, 1], end_state=run.states[-1].copy(),
        )

    def residual_jacobian(self, linear: np.ndarray, x0: np.ndarray | None = None,
                          start_columns: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Gauss-Newton residuals r (3(n+1),), J = r'r, and their Jacobian dr/dc (3(n+1), 2 (2K+1)).

        r = [sqrt(mu w) a_f, sqrt(mu w) a_e, sqrt((1 - mu) w) (theta - theta_d) / A] on the step
        grid, w the trapezoid weights over t_end (as ``Objective.residuals``); by the tangent pass.
        With ``start_columns`` (an explicit x0), six more columns dr/dx0 follow (per SI unit of each state).
        """
        run = self.record(linear, x0)
        dx0, states = run.start_jacobian, run.states
        if start_columns:
            if x0 is None:
                raise ValueError("start_columns needs an explicit start state x0")
            dx0 = np.hstack([dx0, np.eye(6)])
        sens = np.empty((self.n_steps + 1, 3, dx0.shape[1]))
        _tangent(run.partials, run.substeps, self.basis, self.step, np.ascontiguousarray(dx0), sens)
        effort, tracking = self.residual_weights
        r = np.concatenate([states[:, 2] * effort, states[:, 3] * effort, (states[:, 0] - self.theta_d) * tracking])
        R = np.concatenate([sens[:, 1] * effort[:, None], sens[:, 2] * effort[:, None], sens[:, 0] * tracking[:, None]])
        return r, R

    def end_state_jacobian(self, linear: np.ndarray, x0: np.ndarray, coefficients: bool = True) -> EndStateJacobian:
        """x(t_end) from the explicit start x0 (6,) and its Jacobians in x0 and (if ``coefficients``) the
        coefficients: a tangent pass in the six start directions, then (:meth:`coefficient_jacobian`) one in the
        coefficient directions over the same run (each direction's arithmetic is its own: the same to the last
        bit as one pass in all of them; a Newton step needs the first alone, a fifth of the work)."""
        run = self.record(linear, x0)
        return EndStateJacobian(state=run.states[-1].copy(), d_start=self.start_jacobian(run),
                                d_coefficients=self.coefficient_jacobian(run) if coefficients else None, run=run)

    def start_jacobian(self, run: RecordingPass) -> np.ndarray:
        """dx(t_end)/dx0 (6, 6) by a tangent pass in the six start directions over a recorded run (explicit start):
        over a period, the monodromy matrix."""
        S = np.eye(6)
        _tangent(run.partials, run.substeps, np.empty((self.basis.shape[0], 0)), self.step, S, np.empty((0, 3, 6)))
        return S

    def coefficient_jacobian(self, run: RecordingPass) -> np.ndarray:
        """dx(t_end)/dc (6, 2 (2K+1)), the start held fixed, by a tangent pass over a recorded run (explicit start)."""
        S = np.zeros((6, self.size))
        _tangent(run.partials, run.substeps, self.basis, self.step, S, np.empty((0, 3, self.size)))
        return S
