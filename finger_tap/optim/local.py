"""Local stage: SLSQP (scipy) on the Gauss-Newton-scaled coefficients, in rounds.

Each round rescales at the current point (:mod:`finger_tap.optim.scaling`) and runs
SLSQP with central-difference gradients (one batch of 61 simulations each; forward
differences were measured 30 % wrong near the optimum, the curvature being about
1e5 along the stiffest direction) and the bound 0 <= u <= 1 as linear inequalities
on the period grid. Rounds stop when one improves J by less than ``tolerance``
(relative) or after ``rounds``: a fresh scaling restarts the quasi-Newton matrix
from a good approximation instead of letting BFGS learn ten decades of curvature.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from finger_tap.optim.objective import Objective
from finger_tap.optim.scaling import gauss_newton_scaling

#: Excursion of u outside [0, 1] on the fine grid that adds a sample to the constraints.
VIOLATION = 1e-9


@dataclass(frozen=True)
class LocalResult:
    """Outcome of one local solve."""

    x: np.ndarray  #: linear-form coefficients (30,)
    J: float  #: objective at x
    iterations: int  #: SLSQP iterations over all rounds


def refine(objective: Objective, x0: np.ndarray, constraints: np.ndarray, check: np.ndarray, *, iterations: int,
           rounds: int, tolerance: float, report: Callable[[str], None] | None = None) -> LocalResult:
    """Minimize J from x0, feasible on ``constraints`` (the (M, 30) matrix G with u = G x on the grid).

    ``check`` is the same on the fine grid: fine samples the optimum violates join the
    constraints (an exchange method) and earn one more round (two at most), so the
    optimum needs almost no repair afterwards.
    """
    x = np.asarray(x0, dtype=float).copy()
    J = objective.cost(x)
    total, k, extra = 0, 0, 0
    violated = np.zeros(check.shape[0], dtype=bool)
    while k < rounds + extra:
        k += 1
        candidate, nit = _slsqp_round(objective, x, constraints, iterations)
        total += nit
        J_new = objective.cost(candidate)
        gain = (J - J_new) / J if J > 0 else 0.0
        if gain > 0 or violated.any():  # after new constraints, feasibility comes first
            x, J = candidate, J_new
        if report is not None:
            report(f"SQP round {k}: J = {J:.6g} after {nit} iterations")
        u = check @ x
        violated = (u < -VIOLATION) | (u > 1.0 + VIOLATION)
        constraints = np.vstack([constraints, check[violated]])
        if violated.any() and k == rounds + extra and extra < 2:
            extra += 1
        elif gain < tolerance and not violated.any():
            break
    return LocalResult(x, J, total)


def _slsqp_round(objective: Objective, x: np.ndarray, constraints: np.ndarray, iterations: int):
    """One SLSQP run in the Gauss-Newton scaling at x; returns (x after, iterations)."""
    scaling = gauss_newton_scaling(objective, x)
    GS = constraints @ scaling.matrix
    u0 = constraints @ x
    bounds = [
        {"type": "ineq", "fun": lambda z: u0 + GS @ z, "jac": lambda z: GS},
        {"type": "ineq", "fun": lambda z: 1.0 - u0 - GS @ z, "jac": lambda z: -GS},
    ]
    res = minimize(
        lambda z: objective.cost(scaling.to_x(z)), np.zeros(x.size),
        jac=lambda z: scaling.matrix.T @ objective.cost_and_gradient(scaling.to_x(z), central=True)[1],
        constraints=bounds, method="SLSQP", options={"maxiter": iterations, "ftol": 1e-12},
    )
    return scaling.to_x(res.x), int(res.nit)
