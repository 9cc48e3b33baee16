"""Stability of a steady cycle: its Floquet multipliers, and the decay of a perturbation measured by simulation.

The multipliers are the eigenvalues of the monodromy matrix M = dx(T)/dx0 at the cycle's start
(:class:`~finger_tap.optim.cycle.Cycle`), the exact Jacobian of the integrator's one-period map
(tangent pass), so they are those of the discrete map the simulator runs; their error against
the continuous system is the integrator's (docs/STEADY_STATE.md gives it under step refinement).
A small perturbation of the cycle shrinks by about the largest |multiplier| per period, with
no feedback: the rhythm is self-stabilizing when it is below 1, and recovers by a factor e in
-T / ln |multiplier| seconds. :func:`perturbation_decay` measures that rate with the simulator
itself, independently of the tangent pass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from finger_tap.model import Excitation, Plant, State, simulate
from finger_tap.optim.cycle import Cycle, state_scale
from finger_tap.optim.task import Task


@dataclass(frozen=True, eq=False)
class Stability:
    """The Floquet multipliers of a cycle of period ``period`` (s)."""

    multipliers: np.ndarray  #: (6,) complex, by decreasing modulus
    period: float  #: s

    @property
    def largest(self) -> float:
        """The largest |multiplier|: a perturbation shrinks by about this per period (grows if above 1)."""
        return float(abs(self.multipliers[0]))

    @property
    def stable(self) -> bool:
        """Whether every multiplier lies inside the unit circle (the rhythm recovers without feedback)."""
        return self.largest < 1.0

    @property
    def recovery_time(self) -> float:
        """s for the slowest perturbation to shrink by a factor e, -T / ln |multiplier| (inf if not stable)."""
        return self.period / -math.log(self.largest) if self.stable else math.inf


def stability(cycle: Cycle, period: float) -> Stability:
    """The multipliers of ``cycle`` (a period of ``period`` s): the eigenvalues of its monodromy matrix."""
    multipliers = np.linalg.eigvals(cycle.monodromy)
    return Stability(multipliers[np.argsort(-np.abs(multipliers), kind="stable")], float(period))


def perturbation_decay(plant: Plant, task: Task, excitation: Excitation, start: State, perturbation: np.ndarray,
                       periods: int, skip: int = 0) -> float:
    """The mean factor per period by which a perturbation of the cycle's start shrinks, by simulation.

    Simulates ``periods`` periods from ``start + perturbation`` (SI, STATE_NAMES order) and from
    ``start`` and returns (d_n / d_skip)^(1 / (n - skip)), d_k the scaled max-norm distance of the
    two motions at the k-th period boundary (scales: :func:`~finger_tap.optim.cycle.state_scale`);
    ``skip`` periods let the faster modes die out first.
    """
    scale = state_scale(plant, task)
    t_end = periods * task.period
    dt_out = task.period
    base = simulate(plant, excitation, start, t_end, dt_out)
    moved = simulate(plant, excitation, State(start.array + np.asarray(perturbation, dtype=float)), t_end, dt_out)
    states = (np.column_stack([run.theta, run.omega, run.activation, run.fiber_length]) for run in (base, moved))
    distance = np.max(np.abs(next(states) - next(states)) / scale, axis=1)
    return float((distance[periods] / distance[skip]) ** (1.0 / (periods - skip)))
