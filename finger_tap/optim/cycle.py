"""The one-period map of a coefficient set and its fixed point, the steady cycle, by Newton's method.

Played open loop, a Fourier excitation of period T drives the finger through the map
P(x0) = x(T) from a start state x0 at phase 0 (theta_d's phase, so the desired motion
repeats too). Its fixed point x* = P(x*) is the steady cycle the motion settles on when it
is stable; P's Jacobian there, the monodromy matrix M = dx(T)/dx0, has the Floquet
multipliers as eigenvalues (:mod:`finger_tap.optim.floquet`). Both come from the exact
tangent pass of the discrete simulation (:meth:`TaskDerivatives.start_jacobian`) on the
one-period grid, so x* is a fixed point of the integrator's own map: Newton's iteration
x <- x - (M - I)^-1 (P(x) - x) converges quadratically and ends when the scaled residual
max |P(x) - x| / scale is below :data:`TOLERANCE`. A recording pass gives P(x); the tangent pass
over it runs only where a Newton step is taken from x (and at x* when M is asked for): a trial
the step halving rejects, and the converged cycle of a point whose gradient is never asked for,
need none.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from finger_tap.model import Plant
from finger_tap.model.simulation import SimulationError
from finger_tap.optim.derivatives import RecordingPass, TaskDerivatives
from finger_tap.optim.task import Task

#: Periodicity a cycle is solved to: max over the six states of |x(T) - x(0)| / scale (scales: :func:`state_scale`).
TOLERANCE = 1e-10
#: Newton iterations at most (each a recording pass and a tangent pass in the six start directions over one period).
MAX_ITERATIONS = 30
#: Step halvings per Newton iteration before it gives up.
MAX_HALVINGS = 12


class CycleError(SimulationError):
    """No steady cycle was found from the guess (the motion does not settle, or the state left the model's range)."""


def state_scale(plant: Plant, task: Task) -> np.ndarray:
    """Typical size of each state in a tapping cycle: A (rad), 2 pi f A (rad/s), 1, 1, L_opt of each fibre (m)."""
    return np.array([task.amplitude, 2.0 * math.pi * task.frequency * task.amplitude, 1.0, 1.0,
                     plant.flexor.optimal_fiber_length, plant.extensor.optimal_fiber_length])


@dataclass(frozen=True, eq=False)
class Cycle:
    """A steady cycle of one coefficient set: its start state at phase 0 and the period map's Jacobians there."""

    start: np.ndarray  #: x* (6,), SI, STATE_NAMES order
    error: float  #: max |x(T) - x*| / scale at the returned x*
    iterations: int  #: Newton iterations taken
    run: RecordingPass = field(repr=False)  #: the recording pass over the period from x*: its J1, J2 and J
    derivatives: TaskDerivatives = field(repr=False)  #: the one-period grid's

    @cached_property
    def monodromy(self) -> np.ndarray:
        """M = dx(T)/dx0 (6, 6) at x*: a tangent pass over ``run``, when first asked for (a gradient, the Floquet
        multipliers)."""
        return self.derivatives.start_jacobian(self.run)

    @cached_property
    def d_coefficients(self) -> np.ndarray:
        """dx(T)/dc (6, 2 (2K+1)) at x*, start held fixed: a tangent pass over ``run``, when first asked for (only
        a gradient needs it; Newton's iterations need M alone)."""
        return self.derivatives.coefficient_jacobian(self.run)

    def start_sensitivity(self) -> np.ndarray:
        """dx*/dc (6, 2 (2K+1)): how the cycle's start moves with the coefficients, (I - M)^-1 dx(T)/dc."""
        return np.linalg.solve(np.eye(6) - self.monodromy, self.d_coefficients)


class PeriodMap:
    """The one-period map of ``task``'s coefficient sets on ``plant``, its Jacobians and its fixed points."""

    def __init__(self, plant: Plant, task: Task):
        self.plant = plant
        self.task = task.replace(cycles=1)
        self.derivatives = TaskDerivatives.of(plant, self.task)
        self.scale = state_scale(plant, task)
        self.passes = 0  #: recording passes run (each about a simulation of one period)

    def residual(self, state: np.ndarray, start: np.ndarray) -> float:
        """max |x(T) - x0| / scale."""
        return float(np.max(np.abs(state - start) / self.scale))

    def cycle(self, linear: np.ndarray, guess: np.ndarray, tolerance: float = TOLERANCE) -> Cycle:
        """The steady cycle of coefficients ``linear`` (2, 2K+1) by Newton's method from ``guess`` (6,).

        Each iteration takes the Newton step, halved while it does not reduce the residual.
        Raises :class:`CycleError` when no cycle is found within :data:`MAX_ITERATIONS`.
        """
        x = np.array(guess, dtype=float).reshape(6)
        run = self._record(linear, x)
        error = self.residual(run.states[-1], x)
        for iteration in range(MAX_ITERATIONS + 1):
            if error <= tolerance:
                return Cycle(x, error, iteration, run, self.derivatives)
            if iteration == MAX_ITERATIONS:
                break
            with np.errstate(all="ignore"):  # NaN off the model's range: the solve or the halving rejects it
                monodromy = self.derivatives.start_jacobian(run)
            try:
                step = np.linalg.solve(monodromy - np.eye(6), -(run.states[-1] - x))
            except np.linalg.LinAlgError:
                break
            for _ in range(MAX_HALVINGS):
                trial = x + step
                trial_run = self._record(linear, trial)
                trial_error = self.residual(trial_run.states[-1], trial)
                if trial_error < error:  # NaN compares False: a step off the model's range is halved
                    x, run, error = trial, trial_run, trial_error
                    break
                step = 0.5 * step
            else:
                break
        raise CycleError(f"no steady cycle at {self.task.frequency:g} Hz: the period map's residual stayed at "
                         f"{error:.3g} (scaled) after {iteration} Newton iterations")

    def _record(self, linear: np.ndarray, x0: np.ndarray) -> RecordingPass:
        self.passes += 1
        with np.errstate(all="ignore"):  # a state off the model's range gives NaN, which the caller rejects
            return self.derivatives.record(np.asarray(linear, dtype=float).reshape(2, -1), x0)
