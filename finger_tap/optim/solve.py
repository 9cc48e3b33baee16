"""``optimize``: the fastest-tapping optimal control of one task, global search then SQP, multi-start.

Pipeline (MODEL.md section 7; details in docs/OPTIMIZATION.md):

1. candidates: the inverse-dynamics feed-forward guess and, if given, the caller's
   initial excitation (continuation from a neighbouring frequency), repaired onto
   the bound (the guess onto a_min <= u <= 1: below a_min u acts as a_min, see
   feasibility);
2. global stage: one CMA-ES run per start, on the offset, gain and delay of each
   muscle's waveform of the better candidate (:mod:`finger_tap.optim.global_search`),
   each with its own seed and an equal share of the budget;
3. local stage: scaled SLSQP (:mod:`finger_tap.optim.local`) from each run's best
   point (the first run's competes with the candidates), raced round by round (a
   start far behind the leader is dropped; the margin narrows round by round);
4. the best optimum is repaired exactly onto the bound on the 10x finer check grid
   and re-simulated; the spread of J over the starts says how reproducible it is.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace

import numpy as np
from numba import get_num_threads
from threadpoolctl import threadpool_limits

from finger_tap.errors import InputError
from finger_tap.model import Excitation, Plant
from finger_tap.model.simulation import SimulationError
from finger_tap.optim.feasibility import FINE_FACTOR, bound_violation, constraint_matrix, period_grid, repair
from finger_tap.optim.global_search import cma_search
from finger_tap.optim.guess import feedforward_guess
from finger_tap.optim.local import LocalSearch
from finger_tap.optim.objective import Objective
from finger_tap.optim.task import Task, check_reachable

#: Two starts closer than this (Euclidean, in coefficients) count as one.
DISTINCT = 1e-3
#: A start whose J is within AGREE (relative) of a better start's, with coefficients within SAME_BASIN
#: of its norm, is in that start's basin and stops (docs/OPTIMIZATION.md, "Exact gradients in the solver").
AGREE = 1e-2
SAME_BASIN = 0.05


@dataclass(frozen=True)
class SolveSettings:
    """Budget and reproducibility of one solve; the defaults meet docs/OPTIMIZATION.md's speed targets."""

    seed: int = 0  #: seeds CMA-ES; same seed and inputs give the same result
    starts: int = 3  #: local solves, each from its own CMA-ES run
    #: CMA-ES budget, simulations, shared equally by the starts' runs; 0: no global stage (the feed-forward
    #: guess and the caller's initial excitation are the starts)
    global_evaluations: int = 420
    sqp_iterations: int = 40  #: SLSQP iterations per round
    sqp_rounds: int = 3  #: rescaled SLSQP rounds per start and phase at most
    tolerance: float = 1e-3  #: a round improving J by less than this (relative) ends the phase
    race_margin: float = 0.5  #: after round k, a start whose J exceeds the leader's by race_margin / k is dropped
    polish_rounds: int = 0  #: rounds per start after its schedule, no tolerance (see LocalSearch)
    base_starts: int = 0  #: the first base_starts starts are a smaller run's, raced only among themselves

    @classmethod
    def quick(cls) -> SolveSettings:
        """A small budget for CI and smoke runs (one start, short global stage)."""
        return cls(starts=1, global_evaluations=140, sqp_iterations=25, sqp_rounds=3)

    def scaled(self, factor: int) -> SolveSettings:
        """``factor`` times the search budget, containing this run: it can only end lower.

        ``factor`` times the CMA-ES evaluations and the starts (so ``factor`` times as many
        CMA-ES runs of the same length: the first ``starts`` are this run's, same seeds) and
        the rounds per start (this run's schedule of at most 2 ``sqp_rounds``, then
        ``factor - 1`` times as many polish rounds without tolerance). This run's starts race
        among themselves as here, so none is dropped that this run keeps, and each continues
        from where it ended here.
        """
        if self.base_starts:
            raise ValueError("scaled() of a scaled run")
        return replace(self, global_evaluations=self.global_evaluations * factor, starts=self.starts * factor,
                       polish_rounds=self.polish_rounds * factor + (factor - 1) * 2 * self.sqp_rounds,
                       base_starts=self.starts)


@dataclass(frozen=True, eq=False)
class Solution:
    """The optimum of one task and how it was found."""

    excitation: Excitation  #: paper form, frequency and amplitude set
    J: float  #: mu J1 + (1 - mu) J2
    J1: float  #: effort, mean of a_f^2 + a_e^2
    J2: float  #: tracking, mean of ((theta - theta_d) / A)^2
    starts: int  #: local solves run
    J_spread: float  #: max - min of J over the starts (0 for one start)
    constraint_violation: float  #: max excursion of u outside [0, 1] on the 10x finer grid
    solve_seconds: float  #: wall time, s
    simulations: int = 0  #: forward simulations used
    start_costs: tuple[float, ...] = field(default=())  #: J reached from each start
    #: each start's optimum (30,) linear form, as ``start_costs`` (not repaired: within 0 <= u <= 1 on the fine grid)
    start_optima: tuple[np.ndarray, ...] = field(default=(), repr=False)

    def metrics(self) -> dict[str, float | int]:
        """Plain numbers for YAML/JSON."""
        return {
            "J": float(self.J), "J1": float(self.J1), "J2": float(self.J2), "starts": int(self.starts),
            "J_spread": float(self.J_spread),
            "J_spread_relative": float(self.J_spread / self.J) if self.J > 0 else 0.0,
            "constraint_violation": float(self.constraint_violation),
            "solve_seconds": float(self.solve_seconds), "simulations": int(self.simulations),
        }


def optimize(plant: Plant, task: Task, *, settings: SolveSettings | None = None, initial: Excitation | None = None,
             feedforward: bool = True, progress: Callable[[str], None] | None = None,
             cancel: threading.Event | None = None) -> Solution:
    """Optimal excitations for ``task``; raises :class:`~finger_tap.optim.Cancelled` if ``cancel`` is set.

    ``initial`` (any frequency; its coefficients are reused as a shape over one period)
    joins the candidates; with ``feedforward=False`` it is the only one (the feed-forward
    guess is left out: what one start leads to, measured alone). ``progress`` receives
    one-line messages.
    """
    check_reachable(plant, task)
    if initial is not None and initial.order != task.fourier_order:
        raise InputError(f"initial excitation has order {initial.order}, task.fourier_order is {task.fourier_order}")
    if initial is None and not feedforward:
        raise ValueError("feedforward=False needs an initial excitation")
    # SLSQP and the small dense algebra here are far slower with a multithreaded BLAS on a
    # busy 2-core machine (measured 28 ms vs 0.07 ms per SLSQP iteration); the simulator's
    # parallelism is numba's, unaffected.
    with threadpool_limits(limits=1, user_api="blas"):
        return _Solve(plant, task, settings or SolveSettings(), progress, cancel).run(initial, feedforward)


def _distinct(ranked: list[tuple], n: int, chosen: list[np.ndarray]) -> list[np.ndarray]:
    """``chosen`` plus the best points of ``ranked`` ((J, x, ...) items) distinct from all chosen, up to n in all."""
    chosen = list(chosen)
    for _, x, *_ in sorted(ranked, key=lambda item: item[0]):
        if len(chosen) >= n:
            break
        if all(np.linalg.norm(x - s) > DISTINCT for s in chosen):
            chosen.append(x)
    return chosen


def _twin(search: LocalSearch, others: list[LocalSearch], frozen: bool) -> LocalSearch | None:
    """A start at least as good as ``search`` and in the same basin (J within AGREE, coefficients within
    SAME_BASIN of its norm), which makes ``search`` redundant; the lower index wins a tie. ``frozen``
    compares the results at the end of each schedule (polish rounds cannot change them)."""
    def result(s: LocalSearch) -> tuple[float, np.ndarray]:
        return (s.schedule_J, s.schedule_x) if frozen else (s.best_J, s.best_x)

    J, x = result(search)
    for other in others:
        J_other, x_other = result(other)
        ahead = J_other < J or (J_other == J and other.index < search.index)
        near = np.linalg.norm(x - x_other) <= SAME_BASIN * np.linalg.norm(x_other)
        if ahead and near and J <= (1.0 + AGREE) * J_other:
            return other
    return None


def run_starts(searches: list[LocalSearch], *, race_margin: float, base_starts: int = 0,
               say: Callable[[str], None]) -> None:
    """Advance the starts a round at a time until all are done, racing them after each round (:func:`race`).

    The starts are independent between two races: their rounds run on as many cores as numba may
    use (the compiled passes and SLSQP release the GIL; NUMBA_NUM_THREADS=1 makes a solve single-core,
    as a population worker runs it), and each start's path is the same as run one after another.
    """
    with ThreadPoolExecutor(max_workers=get_num_threads()) as pool:
        while not all(search.done for search in searches):
            running = [(k, search) for k, search in enumerate(searches) if not search.done]
            for (k, _), summary in zip(running, pool.map(lambda item: item[1].round(), running), strict=True):
                say(f"start {k + 1}/{len(searches)}: {summary}")
            race(searches, race_margin=race_margin, base_starts=base_starts, say=say)


def race(searches: list[LocalSearch], *, race_margin: float, base_starts: int, say: Callable[[str], None]) -> None:
    """Drop the starts far behind, on the schedule's J (polish rounds cannot change it), with a margin that
    narrows as rounds go by (after round k, ``race_margin`` / k above the leader); and a start in a better
    start's basin (:func:`_twin`). The first ``base_starts`` (all if 0) race only against each other, as in
    the smaller run they come from; further starts against every start."""
    n_base = base_starts or len(searches)
    base_leader = min(search.schedule_J for search in searches[:n_base])
    leader = min(search.best_J for search in searches)
    for k, search in enumerate(searches):
        if search.done or search.polishing:
            continue
        margin = race_margin / search.rounds_run
        if (search.schedule_J > (1.0 + margin) * base_leader if k < n_base
                else search.best_J > (1.0 + margin) * leader):
            search.stop()
            say(f"start {k + 1}/{len(searches)}: raced out at J = {search.best_J:.6g}")
            continue
        # the base run's starts on their schedule's results, as the base run sees them
        twin = _twin(search, [other for other in (searches[:n_base] if k < n_base else searches)
                              if other is not search], frozen=k < n_base)
        if twin is not None:
            search.stop()
            say(f"start {k + 1}/{len(searches)}: joins start {searches.index(twin) + 1}'s optimum "
                f"(J = {search.best_J:.6g}, {twin.best_J:.6g})")


class _Solve:
    """One run of the pipeline of the module docstring, stage by stage."""

    def __init__(self, plant: Plant, task: Task, settings: SolveSettings, progress: Callable[[str], None] | None,
                 cancel: threading.Event | None):
        self.start_time = time.perf_counter()
        self.task = task
        self.settings = settings
        self.progress = progress
        self.objective = Objective(plant, task, cancel)

    def say(self, message: str) -> None:
        if self.progress is not None:
            self.progress(f"{self.task.frequency:g} Hz: {message}")

    def run(self, initial: Excitation | None, feedforward: bool) -> Solution:
        ranked = self.candidates(initial, feedforward)
        searches = self.local_stage(self.global_stage(ranked))
        return self.solution(searches)

    def candidates(self, initial: Excitation | None, feedforward: bool) -> list[tuple[float, np.ndarray]]:
        """(J, x) of the feed-forward guess (if ``feedforward``) and of the caller's initial excitation
        (repaired onto the bound)."""
        pool = [feedforward_guess(self.objective.plant, self.task).linear.ravel()] if feedforward else []
        if initial is not None:
            pool.append(repair(initial.linear, self.task.fourier_order).ravel())
        costs = self.objective.costs(np.array(pool))
        if not np.isfinite(costs).all():
            raise SimulationError(f"the simulation of the initial guess at {self.task.frequency:g} Hz is not finite: "
                                  "the plant or the task is outside the range the model handles")
        self.say(f"initial guess J = {costs.min():.6g}")
        return list(zip(costs.tolist(), pool, strict=True))

    def global_stage(self, ranked: list[tuple[float, np.ndarray]]) -> list[np.ndarray]:
        """One CMA-ES run per start, each with its own seed and an equal share of the budget, on the shape of
        the best candidate; the starts, distinct (the first run's best competes with the candidates)."""
        # independent searches: which basin a run ends near depends on its seed (the generation bests of one
        # run were measured to lead to one basin, docs/OPTIMIZATION.md)
        s = self.settings
        if s.global_evaluations == 0:  # no global stage: the candidates are the starts
            return _distinct(ranked, len(ranked), [])
        origin = min(ranked, key=lambda item: item[0])[1]
        share = max(1, s.global_evaluations // s.starts)
        starts: list[np.ndarray] = []
        best = np.inf
        for k in range(s.starts):
            found = cma_search(self.objective, origin, evaluations=share, seed=s.seed + 1000 * k, report=self.say)
            best = min(best, found[0][0])
            starts = _distinct(found + (ranked if k == 0 else []), len(starts) + 1, starts)
        self.say(f"global stage J = {best:.6g} ({s.starts} CMA-ES runs)")
        return starts

    def local_stage(self, starts: list[np.ndarray]) -> list[LocalSearch]:
        """Scaled SLSQP from each start, round by round, racing the starts (:func:`run_starts`)."""
        s = self.settings
        order = self.task.fourier_order
        constraints, check = constraint_matrix(order), constraint_matrix(order, FINE_FACTOR)
        searches = [LocalSearch(self.objective, x, constraints, check, iterations=s.sqp_iterations,
                                rounds=s.sqp_rounds, tolerance=s.tolerance, polish=s.polish_rounds, index=k)
                    for k, x in enumerate(starts)]
        run_starts(searches, race_margin=s.race_margin, base_starts=s.base_starts, say=self.say)
        return searches

    def solution(self, searches: list[LocalSearch]) -> Solution:
        """The best start's optimum, repaired onto [0, 1] (only a rare overshoot above 1 moves it), re-simulated."""
        order = self.task.fourier_order
        best = min(searches, key=lambda search: search.best_J)
        x = repair(best.best_x.reshape(2, -1), order)
        J1, J2, J = (float(v[0]) for v in self.objective.terms(x.ravel()))
        start_costs = tuple(search.best_J for search in searches)
        solution = Solution(
            excitation=Excitation.from_linear(self.task.frequency, x, self.task.amplitude),
            J=J, J1=J1, J2=J2, starts=len(searches), J_spread=max(start_costs) - min(start_costs),
            constraint_violation=bound_violation(x, period_grid(order, FINE_FACTOR)),
            solve_seconds=time.perf_counter() - self.start_time, simulations=self.objective.simulations,
            start_costs=start_costs, start_optima=tuple(search.best_x.copy() for search in searches),
        )
        self.say(f"J = {J:.6g} (J1 = {J1:.4g}, J2 = {J2:.4g}) from {len(searches)} starts in "
                 f"{solution.solve_seconds:.1f} s")
        return solution
