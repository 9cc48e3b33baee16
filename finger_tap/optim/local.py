"""Local stage: SLSQP (scipy) on the Gauss-Newton-scaled coordinates, in rounds.

Each round rescales at the current point (:mod:`finger_tap.optim.scaling`, from the exact
residual Jacobian) and runs SLSQP in the scaled coordinates z, with the exact gradient
(one adjoint run gives J and dJ/dz together) and the bound on u as linear inequalities on
the period grid. A fresh scaling each round restarts the quasi-Newton matrix from a good
approximation instead of letting BFGS learn ten decades of curvature. (Finite differences
along z needed a step of 1e-8 to be within 3 % near the optimum, 31 simulations each;
see docs/OPTIMIZATION.md.)
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
from scipy.optimize import minimize

from finger_tap.optim.derivatives import RecordingPass
from finger_tap.optim.feasibility import project
from finger_tap.optim.objective import Objective
from finger_tap.optim.scaling import Scaling, gauss_newton_scaling

#: SLSQP sees a bound at a grid sample only where u is within this of it at the round's start (its
#: subproblem's cost grows with the rows: 600 of them took half the local stage's time at 6 Hz);
#: a sample that a round's steps carry further joins by the exchange, and the projection keeps the
#: iterate feasible. Measured: docs/OPTIMIZATION.md, "Exact gradients in the solver".
SCREEN = 0.25
#: Excursion of u outside [0, 1] on the fine grid that adds a sample to the constraints.
VIOLATION = 1e-9


class LocalSearch:
    """One start of the local stage, advanced a round at a time (so starts can be raced).

    ``constraints`` is the (M, 30) matrix G with u = G x on the period grid, ``check``
    the same on the fine grid. SLSQP keeps u within the bounds on the period grid only;
    its result is projected onto the bounds on the fine grid (the nearest point in the
    round's scaling, :func:`~finger_tap.optim.feasibility.project`: between grid samples
    u dips by up to 2e-4, and the affine repair used before cost 0.4 % of J at 6 Hz), so
    every iterate is feasible. Fine samples the raw SLSQP result violated also join the
    constraints (an exchange method), so later rounds need smaller projections.

    Schedule: two phases, first with a_min <= u <= 1, so no muscle can sink into the dead
    zone below a_min where J is flat (see :mod:`finger_tap.optim.feasibility`); then, from
    that optimum, with 0 <= u <= 1, where the series may ring below a_min for free
    (measured 2-4 % lower J at 2, 3 and 6 Hz). Each phase ends when a round gains less
    than ``tolerance`` (relative), or after ``rounds`` rounds. Then up to ``polish``
    further rounds of the last phase with no tolerance (stopping only when a round finds
    nothing better, after which every further round would repeat it): more budget
    continues the same path, so it can only end lower (:meth:`SolveSettings.scaled`).
    A warm start from an optimum (``relaxed``) runs the last phase only. ``step_bound`` (if given) keeps
    each scaled coordinate of SLSQP's iterates within that distance of the round's start: a trust region
    for objectives far from quadratic on the Gauss-Newton scale (the steady cycle's, :mod:`~finger_tap.optim.periodic`).
    """

    def __init__(self, objective: Objective, x0: np.ndarray, constraints: np.ndarray, check: np.ndarray, *,
                 iterations: int, rounds: int, tolerance: float, polish: int = 0, relaxed: bool = False,
                 index: int = 0, step_bound: float | None = None):
        self.objective = objective
        self.index = index  #: the start's place in its solve (ties between starts go to the lower)
        self.x = np.asarray(x0, dtype=float).copy()
        self.J = objective.cost(self.x)
        self.start_J = self.J  #: J of the start
        self.grid = constraints
        self.check = check
        self._exchanged = np.zeros(check.shape[0], dtype=bool)
        self.iterations = iterations
        self.rounds = rounds
        self.tolerance = tolerance
        self.polish = polish
        self.step_bound = step_bound
        self.lower = 0.0 if relaxed else objective.lower  #: current lower bound on u: a_min, then 0
        self.done = False
        self.polishing = False  #: the schedule is over, polish rounds run
        self.rounds_run = 0
        self.sqp_iterations = 0
        self._phase_start = 0
        self._feasible = not self._violations(self.lower).any()
        #: Best iterate within 0 <= u <= 1 so far (the start is one): the result, never worse than the start.
        self.best_x, self.best_J = self.x, self.J
        #: best_J when the schedule ended (frozen then): what racing compares, so polishing cannot change it.
        self.schedule_J = self.J
        self.schedule_x = self.x  #: best_x when the schedule ended (frozen then), as schedule_J

    def _violations(self, lower: float, x: np.ndarray | None = None) -> np.ndarray:
        u = self.check @ (self.x if x is None else x)
        return (u < lower - VIOLATION) | (u > 1.0 + VIOLATION)

    def round(self, deadline: float | None = None, give_up: float | None = None) -> str:
        """Run one SLSQP round, its iterations stopped at ``deadline`` (a ``time.perf_counter()`` value) if
        given, its projection onto the fine grid at ``give_up`` (the round then keeps the iterate it started
        from); returns a one-line summary."""
        constraints = np.vstack([self.grid, self.check[self._exchanged]])
        raw, nit, scaling = _slsqp_round(self.objective, self.x, constraints, self.lower, self.iterations, deadline,
                                         self.step_bound)
        halted = deadline is not None and time.perf_counter() >= deadline
        self.rounds_run += 1
        self.sqp_iterations += nit
        self._exchanged |= self._violations(self.lower, raw)
        candidate = project(raw, scaling.matrix, self.check, self.lower, give_up=give_up)
        if candidate is None:  # out of time (a feasible start is always in reach: the start itself is feasible)
            candidate, J_new = self.x, self.J  # its cost is known: no simulation on a deadline's last milliseconds
        else:
            J_new = self.objective.cost(candidate)
        gain = (self.J - J_new) / self.J if self.J > 0 else 0.0
        if gain > 0 or not self._feasible:  # an infeasible start: feasibility comes first
            self.x, self.J, self._feasible = candidate, J_new, True
        if self.J < self.best_J and not self._violations(0.0).any():
            self.best_x, self.best_J = self.x, self.J
        stage = "polish" if self.polishing else f"u >= {self.lower:g}"
        summary = (f"SQP round {self.rounds_run} ({stage}): J = {J_new:.6g} after {nit} iterations, "
                   f"best {self.best_J:.6g}")
        if halted:  # a round the deadline cut short says nothing about the schedule: it is not judged
            return summary
        if self.polishing:
            self.polish -= 1
            self.done = gain <= 0 or self.polish <= 0
            return summary
        if self.rounds_run - self._phase_start >= self.rounds or gain < self.tolerance:
            if self.lower > 0.0:
                self.lower, self._phase_start = 0.0, self.rounds_run
                self.x, self.J = self.best_x, self.best_J
            else:
                self.polishing = self.polish > 0
                self.done = not self.polishing
                self.x, self.J = self.best_x, self.best_J
        if not self.polishing:
            self.schedule_J, self.schedule_x = self.best_J, self.best_x
        return summary

    def stop(self) -> None:
        """Drop this start (raced out)."""
        self.done = True


class _LineSearch:
    """Where SLSQP's line search stands, so that a trial it is bound to reject is not simulated to the end.

    SLSQP (Kraft's, as scipy's ``slsqp.c`` runs it) starts each line search at the point where it last
    asked for the gradient, with merit t0 = J0 plus an L1 penalty of the violated constraints, and
    h3 = g' s (the directional derivative along the step s so far, less that penalty). After a trial with
    merit increase h1 = t - t0 it stops if h1 <= h3 / 10 or the trial was its 11th; otherwise it scales the
    step by max(h3 / (2 (h3 - h1)), 0.1). Once h1 >= -4 h3 that factor is 0.1 whatever h1 is: any J
    above J0 + 4 |h3| leads to the same next step, so the recording pass may stop as soon as J so far
    passes it (it only grows). Where the start violates a constraint (its penalty is SLSQP's, not known
    here) nothing is cut; the margins cover the rounding of SLSQP's own sums. The path, the iterates and
    the optimum are the same as with every trial simulated to the end (``test_optim_local.py``).
    """

    LAST_CUT_TRIAL = 10  #: the 11th trial is taken whatever its J: its J must be exact
    RELATIVE_MARGIN = 1e-6
    ABSOLUTE_MARGIN = 1e-12  #: relative to J0

    def __init__(self, least_slack: Callable[[np.ndarray], float]):
        self.least_slack = least_slack  #: the smallest constraint value at z, as SLSQP evaluates it
        self.z0: np.ndarray | None = None
        self.J0 = math.nan
        self.g0 = np.empty(0)
        self.trials = 0
        self.feasible = False

    def start(self, z: np.ndarray, J: float, g: np.ndarray) -> None:
        """SLSQP took z (J, gradient g in z): its next line search starts here."""
        self.z0, self.J0, self.g0, self.trials = z.copy(), J, g, 0
        self.feasible = self.least_slack(z) >= 0.0

    def cutoff(self, z: np.ndarray) -> float:
        """The J above which the trial z is rejected with the step cut by 10 (``inf``: its J must be exact)."""
        self.trials += 1
        if self.z0 is None or not self.feasible or self.trials > self.LAST_CUT_TRIAL:
            return math.inf
        slope = float(self.g0 @ (z - self.z0))
        if not slope < 0.0:
            return math.inf
        return self.J0 + 4.0 * (-slope) * (1.0 + self.RELATIVE_MARGIN) + self.ABSOLUTE_MARGIN * abs(self.J0)


def _slsqp_round(objective: Objective, x: np.ndarray, constraints: np.ndarray, lower: float,
                 iterations: int, deadline: float | None = None,
                 step_bound: float | None = None) -> tuple[np.ndarray, int, Scaling]:
    """One SLSQP run in the Gauss-Newton scaling at x with lower <= u <= 1 on the rows of ``constraints``,
    stopped after the first iteration that ends past ``deadline`` (``time.perf_counter()``), if given, with
    every scaled coordinate within ``step_bound`` of 0 if given.

    Returns (x after, iterations, the scaling).
    """
    scaling = gauss_newton_scaling(objective, x)
    GS = constraints @ scaling.matrix
    u0 = constraints @ x
    low, high = u0 < lower + SCREEN, u0 > 1.0 - SCREEN  # the rows that can become active within the round
    GL, GH, uL, uH = GS[low], GS[high], u0[low], u0[high]
    bounds = [
        {"type": "ineq", "fun": lambda z: uL - lower + GL @ z, "jac": lambda z: GL},
        {"type": "ineq", "fun": lambda z: 1.0 - uH - GH @ z, "jac": lambda z: -GH},
    ]
    # SLSQP asks for J at every trial point of its line search and for the gradient only at the point it
    # takes: the recording pass gives J, the adjoint pass over the same record the gradient when asked
    # (a trial above its line search's cutoff is only known to be above it: exact is False)
    last: dict[bytes, tuple[float, RecordingPass, bool]] = {}
    search = _LineSearch(lambda z: min(bounds[0]["fun"](z).min(initial=0.0), bounds[1]["fun"](z).min(initial=0.0)))

    def record(z: np.ndarray, cutoff: float = math.inf) -> tuple[float, RecordingPass]:
        key = z.tobytes()
        if key not in last or (cutoff == math.inf and not last[key][2]):
            last.clear()
            J, run = objective.recorded_cost(scaling.to_x(z), cutoff)
            last[key] = (J, run, J <= cutoff)
        return last[key][:2]

    def cost(z: np.ndarray) -> float:
        return record(z, search.cutoff(z))[0]

    def gradient(z: np.ndarray) -> np.ndarray:
        J, run = record(z)
        g = scaling.matrix.T @ objective.gradient(run)
        search.start(z, J, g)
        return g

    def halt(intermediate_result) -> None:  # scipy passes the iterate; the clock decides
        if deadline is not None and time.perf_counter() >= deadline:
            raise StopIteration

    res = minimize(
        cost, np.zeros(x.size), jac=gradient, callback=halt,
        constraints=bounds, method="SLSQP", options={"maxiter": iterations, "ftol": 1e-12},
        bounds=None if step_bound is None else [(-step_bound, step_bound)] * x.size,
    )
    return scaling.to_x(res.x), int(res.nit), scaling
