"""Periodic optimal control: the 30 coefficients and the start state of a steady tapping cycle.

The transient problem (:func:`~finger_tap.optim.optimize`) scores three cycles from theta_d(0),
theta_d'(0); played on, its optimum settles on another cycle (docs/STEADY_STATE.md). Here the
cost is that of the steady cycle itself: J(c) = mu J1 + (1 - mu) J2 over one period from
x*(c), the fixed point of the period map (:mod:`finger_tap.optim.cycle`), so every motion
scored repeats (all six states equal after one period, to :data:`~finger_tap.optim.cycle.TOLERANCE`).

This is shooting with the start eliminated: x* is solved by Newton's method at every
evaluation (warm from the last one), and the implicit function theorem gives its
sensitivity dx*/dc = (I - M)^-1 dx(T)/dc, M the monodromy matrix, so the exact gradient is
dJ/dc + dJ/dx0 dx*/dc and the Gauss-Newton residual Jacobian R_c + R_x0 dx*/dc, both from the
tangent and adjoint passes of the discrete simulation. The reduced problem has the transient
one's variables and bound, so it runs on the same local stage
(:class:`~finger_tap.optim.local.LocalSearch`: Gauss-Newton scaling, SLSQP with exact gradients,
0 <= u <= 1 on the grid, projection onto the 10x finer one). Its starts are the transient
solve's optima (multi-start, seeded), each from its state after :attr:`PeriodicSettings.settle_cycles`
cycles of open-loop play, which is close to that optimum's own steady cycle.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from threadpoolctl import threadpool_limits

from finger_tap.model import Excitation, Plant, State
from finger_tap.optim.cycle import CycleError, PeriodMap
from finger_tap.optim.feasibility import FINE_FACTOR, bound_violation, constraint_matrix, period_grid, repair
from finger_tap.optim.floquet import Stability, stability
from finger_tap.optim.local import LocalSearch
from finger_tap.optim.objective import Cancelled
from finger_tap.optim.solve import DISTINCT, Solution, SolveSettings, optimize, run_starts
from finger_tap.optim.task import Task

#: J reported for coefficients without a steady cycle (J of tapping optima is 1e-4 to 1): SLSQP's line search
#: backs off from it, and the local stage never keeps it.
NO_CYCLE_COST = 1e3
#: Trust region of the local stage's SLSQP, in Gauss-Newton-scaled coordinates. The steady cycle moves with the
#: coefficients by (I - M)^-1 dx(T)/dc, 25-40 times their direct effect at 6 Hz (largest multiplier 0.96-0.98):
#: J is far from quadratic on that scale, and unbounded first steps left two of three starts at 6 Hz where they
#: began (J 74 and no cycle); with this bound all three reach J within 1 % (docs/STEADY_STATE.md).
STEP_BOUND = 1.0


@dataclass(frozen=True)
class PeriodicSettings:
    """Budget of a periodic solve: the transient solve whose optima are its starts, then the local stage."""

    solve: SolveSettings = field(default_factory=SolveSettings)  #: the transient (3-cycle) solve
    settle_cycles: int = 3  #: cycles of open-loop play from the task's start before each start's Newton solve
    sqp_iterations: int = 40  #: SLSQP iterations per round
    sqp_rounds: int = 4  #: rounds per start at most
    tolerance: float = 1e-4  #: a round improving J by less than this (relative) ends a start
    #: after round k, a start whose J exceeds the leader's by race_margin / k is dropped (as in the transient solve)
    race_margin: float = 0.5

    @classmethod
    def quick(cls) -> PeriodicSettings:
        """A small budget for CI and smoke runs."""
        return cls(solve=SolveSettings.quick(), sqp_iterations=25, sqp_rounds=3)


class PeriodicObjective:
    """J, its exact gradient and the Gauss-Newton residuals of the steady cycle of each coefficient set.

    The interface of :class:`~finger_tap.optim.objective.Objective` that the local stage uses;
    one per start. Each Newton solve starts from the cycle of the lowest J evaluated so far
    (``guess`` (6,) at first): the iterates of a round stay near it, and a cycle far from it
    (a wild trial point's, or another, unstable, cycle of the same coefficients) is never the
    guess. ``failures`` counts coefficient sets without a steady cycle.
    """

    def __init__(self, plant: Plant, task: Task, guess: np.ndarray, cancel: threading.Event | None = None):
        self.plant = plant
        self.task = task
        self.period_map = PeriodMap(plant, task)
        self.derivatives = self.period_map.derivatives
        self.cancel = cancel
        self.lower = plant.muscle.minimum_activation
        self.guess = np.array(guess, dtype=float)
        self.best_cost = np.inf  #: the lowest J evaluated, whose cycle start is ``guess``
        self.simulations = 0
        self.failures = 0

    def cycle(self, x: np.ndarray):
        """The steady cycle of coefficients x (30,), by Newton's method from ``guess``."""
        if self.cancel is not None and self.cancel.is_set():
            raise Cancelled("optimization cancelled")
        linear = np.asarray(x, dtype=float).reshape(2, -1)
        before = self.period_map.passes
        try:
            try:
                found = self.period_map.cycle(linear, self.guess)
            except CycleError:  # far from the last cycle: from a settled state of these coefficients
                found = self.period_map.cycle(linear, self._settled(linear))
        finally:
            self.simulations += self.period_map.passes - before
        return found

    def _settled(self, linear: np.ndarray) -> np.ndarray:
        """The state after 20 periods of these coefficients from the last guess (an attracting cycle pulls it in)."""
        x = self.guess
        for _ in range(20):
            x = self.period_map.derivatives.record(linear, x).states[-1].copy()  # the end state, no adjoint
        return x

    def recorded_cost(self, x: np.ndarray, cutoff: float = math.inf) -> tuple[float, tuple | None]:
        """J of the steady cycle of x (30,) (:data:`NO_CYCLE_COST` if it has none) and what :meth:`gradient`
        needs: the cycle and the recording pass from its start (the Newton solve's last, so J costs no pass of
        its own; ``cutoff``, the interface of :meth:`Objective.recorded_cost
        <finger_tap.optim.objective.Objective.recorded_cost>`, has nothing left to cut)."""
        try:
            found = self.cycle(x)
        except CycleError:
            self.failures += 1
            return NO_CYCLE_COST, None
        run = found.run
        if run.cost < self.best_cost:
            self.best_cost, self.guess = run.cost, found.start
        return run.cost, (found, run)

    def gradient(self, recorded: tuple | None) -> np.ndarray:
        """dJ/dc (30,) at a point :meth:`recorded_cost` recorded, the cycle's start following the coefficients
        (zero where there is no cycle)."""
        if recorded is None:
            return np.zeros(self.derivatives.size)
        found, run = recorded
        g = self.derivatives.gradient(run)
        return g.gradient.ravel() + g.gradient_start @ found.start_sensitivity()

    def cost(self, x: np.ndarray) -> float:
        """J of the steady cycle of x (30,); :data:`NO_CYCLE_COST` if it has none."""
        return self.recorded_cost(x)[0]

    def cost_and_gradient(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """J and dJ/dc (30,) with the cycle's start following the coefficients."""
        J, recorded = self.recorded_cost(x)
        return J, self.gradient(recorded)

    def residuals_and_jacobian(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals (m,) of the steady cycle (J = r'r) and their Jacobian (m, 30), the start following."""
        found = self.cycle(x)
        self.simulations += 1
        r, R = self.derivatives.residual_jacobian(np.asarray(x, dtype=float).reshape(2, -1), found.start,
                                                  start_columns=True)
        n = np.size(x)
        return r, R[:, :n] + R[:, n:] @ found.start_sensitivity()


@dataclass(frozen=True, eq=False)
class PeriodicSolution:
    """The periodic optimum of one task: coefficients, the cycle's start state, its cost and stability."""

    excitation: Excitation  #: paper form, frequency and amplitude set
    start: State  #: the cycle's state at phase 0 (t = k / f)
    J: float  #: mu J1 + (1 - mu) J2 over one period of the steady cycle
    J1: float
    J2: float
    periodicity_error: float  #: max |x(T) - x(0)| / scale over the six states, by the simulator
    stability: Stability  #: Floquet multipliers of the cycle
    transient: Solution  #: the transient (3-cycle) solve whose optima were the starts
    starts: int  #: starts of the periodic stage
    J_spread: float  #: max - min of J over those starts
    constraint_violation: float  #: max excursion of u outside [0, 1] on the 10x finer grid
    solve_seconds: float  #: wall time of both stages, s
    simulations: int  #: forward runs of both stages (a period-map pass or a gradient counts one)

    def metrics(self) -> dict[str, float | int]:
        """Plain numbers for YAML/JSON."""
        return {
            "J": float(self.J), "J1": float(self.J1), "J2": float(self.J2), "periodic": 1,
            "periodicity_error": float(self.periodicity_error),
            "largest_multiplier": float(self.stability.largest), "transient_J": float(self.transient.J),
            "starts": int(self.starts), "J_spread": float(self.J_spread),
            "constraint_violation": float(self.constraint_violation),
            "solve_seconds": float(self.solve_seconds), "simulations": int(self.simulations),
        }


def optimize_periodic(plant: Plant, task: Task, *, settings: PeriodicSettings | None = None,
                      initial: Excitation | None = None, transient: Solution | None = None,
                      progress: Callable[[str], None] | None = None,
                      cancel: threading.Event | None = None) -> PeriodicSolution:
    """The periodic optimum of ``task`` (its frequency, amplitude, mu and order; its cycle count is not used).

    ``initial`` joins the transient solve's candidates (continuation), as in
    :func:`~finger_tap.optim.optimize`. ``transient``: this task's transient solve, already run
    (the study's sweep case): its optima are the starts and it is not solved again; ``initial``
    (its coefficients at this frequency, repaired onto the bound) then joins them as one more
    start. Raises :class:`~finger_tap.optim.Cancelled` if ``cancel`` is set,
    :class:`~finger_tap.optim.cycle.CycleError` if no start has a steady cycle.
    """
    clock = time.perf_counter()
    s = settings or PeriodicSettings()

    def say(message: str) -> None:
        if progress is not None:
            progress(f"{task.frequency:g} Hz periodic: {message}")

    extra: list[np.ndarray] = []
    if transient is None:
        transient = optimize(plant, task, settings=s.solve, initial=initial, progress=progress, cancel=cancel)
    elif initial is not None:
        extra.append(repair(initial.linear, task.fourier_order).ravel())
    with threadpool_limits(limits=1, user_api="blas"):  # small dense algebra, as in optimize
        searches = _starts(plant, task, transient, extra, s, cancel, say)
        if not searches:
            raise CycleError(f"no steady cycle at {task.frequency:g} Hz from any of the transient optima")
        run_starts(searches, race_margin=s.race_margin, say=say)
        best = min(searches, key=lambda search: search.best_J)
        order = task.fourier_order
        linear = repair(best.best_x.reshape(2, -1), order)
        found = best.objective.cycle(linear.ravel())  # from the best point's cycle: the guess
    excitation = Excitation.from_linear(task.frequency, linear, task.amplitude)
    start = State(found.start)
    run = task.simulate(plant, excitation, start=start, t_end=task.period)  # the simulator's own account
    period_map = best.objective.period_map
    costs = [search.best_J for search in searches]
    solution = PeriodicSolution(
        excitation=excitation, start=start, J=float(task.cost(run.effort, run.tracking)), J1=run.effort,
        J2=float(run.tracking), periodicity_error=period_map.residual(run.state(-1).array, found.start),
        stability=stability(found, task.period), transient=transient, starts=len(searches),
        J_spread=max(costs) - min(costs), constraint_violation=bound_violation(linear, period_grid(order, FINE_FACTOR)),
        solve_seconds=time.perf_counter() - clock,
        simulations=transient.simulations + sum(search.objective.simulations for search in searches),
    )
    say(f"J = {solution.J:.6g} (J1 = {solution.J1:.4g}, J2 = {solution.J2:.4g}; transient optimum "
        f"{transient.J:.6g}), largest |multiplier| {solution.stability.largest:.4g}, in {solution.solve_seconds:.1f} s")
    return solution


def _starts(plant: Plant, task: Task, transient: Solution, extra: list[np.ndarray], s: PeriodicSettings,
            cancel: threading.Event | None, say: Callable[[str], None]) -> list[LocalSearch]:
    """One local search per distinct transient optimum (best first), then per ``extra`` point (30,), that has a
    steady cycle, each from its settled state."""
    order = task.fourier_order
    constraints, check = constraint_matrix(order), constraint_matrix(order, FINE_FACTOR)
    ranked = sorted(zip(transient.start_costs, transient.start_optima, strict=True), key=lambda item: item[0])
    chosen: list[tuple[str, np.ndarray]] = []
    for origin, x in [("the transient optimum", x) for _, x in ranked] + [("the continuation", x) for x in extra]:
        if all(np.linalg.norm(x - other) > DISTINCT for _, other in chosen):
            chosen.append((origin, x))
    searches = []
    for k, (origin, x) in enumerate(chosen):
        excitation = Excitation.from_linear(task.frequency, x.reshape(2, -1), task.amplitude)
        settled = task.simulate(plant, excitation, t_end=s.settle_cycles * task.period).state(-1).array
        objective = PeriodicObjective(plant, task, settled, cancel)
        search = LocalSearch(objective, x, constraints, check, iterations=s.sqp_iterations, rounds=s.sqp_rounds,
                             tolerance=s.tolerance, relaxed=True, index=k, step_bound=STEP_BOUND)
        if search.J >= NO_CYCLE_COST:
            say(f"start {k + 1}: {origin} has no steady cycle; dropped")
            continue
        say(f"start {k + 1}: {origin}'s own steady cycle has J = {search.J:.6g}")
        searches.append(search)
    return searches
