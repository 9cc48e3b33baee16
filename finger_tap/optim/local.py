"""Local stage: SLSQP (scipy) on the Gauss-Newton-scaled coefficients, in rounds.

Each round rescales at the current point (:mod:`finger_tap.optim.scaling`) and runs
SLSQP in the scaled coordinates z, with forward-difference gradients along them (one
batch of 31 simulations; forward differences in the raw coefficients were measured
30 % wrong near the optimum, the curvature being about 1e5 along the stiffest
direction, but in z it is about 1) and the bound on u as linear inequalities on
the period grid.
A fresh scaling each round restarts the quasi-Newton matrix from a good
approximation instead of letting BFGS learn ten decades of curvature.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

from finger_tap.optim.objective import Objective
from finger_tap.optim.scaling import gauss_newton_scaling

#: Excursion of u outside [0, 1] on the fine grid that adds a sample to the constraints.
VIOLATION = 1e-9


class LocalSearch:
    """One start of the local stage, advanced a round at a time (so starts can be raced).

    ``constraints`` is the (M, 30) matrix G with u = G x on the period grid, ``check``
    the same on the fine grid: fine samples the iterate violates join the constraints
    (an exchange method) and earn one more round (two at most), so the optimum needs
    almost no repair afterwards.

    Two phases: first with a_min <= u <= 1, so no muscle can sink into the dead zone
    below a_min where J is flat (see :mod:`finger_tap.optim.feasibility`); then, from
    that optimum, with 0 <= u <= 1, where the series may ring below a_min for free
    (measured 2-4 % lower J at 2, 3 and 6 Hz). Each phase ends when a round gains less
    than ``tolerance`` (relative) on a feasible iterate, or after ``rounds`` rounds.
    """

    def __init__(self, objective: Objective, x0: np.ndarray, constraints: np.ndarray, check: np.ndarray, *,
                 iterations: int, rounds: int, tolerance: float):
        self.objective = objective
        self.x = np.asarray(x0, dtype=float).copy()
        self.J = objective.cost(self.x)
        self.grid = constraints
        self.check = check
        self._exchanged = np.zeros(check.shape[0], dtype=bool)
        self.iterations = iterations
        self.rounds = rounds
        self.tolerance = tolerance
        self.lower = objective.lower  #: current lower bound on u: a_min, then 0
        self.done = False
        self.rounds_run = 0
        self.sqp_iterations = 0
        self._phase_start = 0
        self._extra = 0
        self._violated = self._violations(self.lower).any()
        #: Best iterate within 0 <= u <= 1 so far (the start is one): the result, never worse than the start.
        self.best_x, self.best_J = self.x, self.J

    def _violations(self, lower: float) -> np.ndarray:
        u = self.check @ self.x
        return (u < lower - VIOLATION) | (u > 1.0 + VIOLATION)

    def round(self) -> str:
        """Run one SLSQP round; returns a one-line summary."""
        constraints = np.vstack([self.grid, self.check[self._exchanged]])
        candidate, nit = _slsqp_round(self.objective, self.x, constraints, self.lower, self.iterations)
        self.rounds_run += 1
        self.sqp_iterations += nit
        J_new = self.objective.cost(candidate)
        gain = (self.J - J_new) / self.J if self.J > 0 else 0.0
        if gain > 0 or self._violated:  # an infeasible iterate: feasibility comes first
            self.x, self.J = candidate, J_new
        if self.J < self.best_J and not self._violations(0.0).any():
            self.best_x, self.best_J = self.x, self.J
        violated = self._violations(self.lower)
        self._violated = bool(violated.any())
        self._exchanged |= violated
        last = self.rounds_run - self._phase_start >= self.rounds + self._extra
        summary = (f"SQP round {self.rounds_run} (u >= {self.lower:g}): J = {self.J:.6g} after {nit} iterations, "
                   f"best {self.best_J:.6g}")
        if self._violated and last and self._extra < 2:
            self._extra += 1
        elif last or (gain < self.tolerance and not self._violated):
            if self.lower > 0.0:
                self.lower, self._phase_start, self._extra = 0.0, self.rounds_run, 0
                self.x, self.J = self.best_x, self.best_J
                self._violated = False
            else:
                self.done = True
        return summary

    def stop(self) -> None:
        """Drop this start (raced out)."""
        self.done = True


def _slsqp_round(objective: Objective, x: np.ndarray, constraints: np.ndarray, lower: float, iterations: int):
    """One SLSQP run in the Gauss-Newton scaling at x with lower <= u <= 1; returns (x after, iterations)."""
    scaling = gauss_newton_scaling(objective, x)
    GS = constraints @ scaling.matrix
    u0 = constraints @ x
    bounds = [
        {"type": "ineq", "fun": lambda z: u0 - lower + GS @ z, "jac": lambda z: GS},
        {"type": "ineq", "fun": lambda z: 1.0 - u0 - GS @ z, "jac": lambda z: -GS},
    ]
    res = minimize(
        lambda z: objective.cost(scaling.to_x(z)), np.zeros(x.size),
        jac=lambda z: objective.cost_and_directional_gradient(scaling.to_x(z), scaling.matrix)[1],
        constraints=bounds, method="SLSQP", options={"maxiter": iterations, "ftol": 1e-12},
    )
    return scaling.to_x(res.x), int(res.nit)
