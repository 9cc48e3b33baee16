"""Warm-started re-planning: the best feasible excitation for a horizon from a given state, by a deadline.

The closed loop re-plans once per period from the state the finger is in, and the study's
sweep continues from a neighbour's optimum; both start from a previous optimum and need an
answer in bounded time. :func:`replan` optimizes the 30 coefficients for the horizon
[t0, t0 + T] of the motion (default: one period from t0) from the given start state, by the
local stage's rounds (:class:`~finger_tap.optim.local.LocalSearch`: exact gradients in the
Gauss-Newton scaling, every kept iterate feasible on the fine grid), warm: the previous
optimum already uses the range below a_min, so only the last phase (0 <= u <= 1) runs.
When the deadline comes, the rounds stop after their current SLSQP iteration (a projection
still running is dropped) and the best feasible plan so far is returned: never worse than the
previous excitation from that state.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, replace

import numpy as np
from threadpoolctl import ThreadpoolController

from finger_tap.errors import InputError
from finger_tap.model import Excitation, Plant, State
from finger_tap.optim.batch import BatchSimulator
from finger_tap.optim.feasibility import FINE_FACTOR, bound_violation, constraint_matrix, period_grid, repair
from finger_tap.optim.local import LocalSearch
from finger_tap.optim.objective import Objective
from finger_tap.optim.task import Task

#: Share of the time budget kept for the SLSQP iteration under way at the stop, the round's projection and
#: the plan's evaluation (measured: docs/OPTIMIZATION.md, "Re-planning").
RESERVE = 0.15
#: Share of the time budget kept for the plan's evaluation alone: a round's projection still running then is
#: dropped and the round keeps its start (a projection onto the fine grid took up to 70 ms after an SLSQP step
#: far past the bounds).
EVALUATION_RESERVE = 0.05
#: The BLAS libraries, found once (threadpool_limits scans the process's libraries on every call: 14 ms
#: measured under load, a third of a re-plan's budget).
_BLAS = ThreadpoolController()


@dataclass(frozen=True)
class ReplanSettings:
    """Budget of one re-plan besides its deadline."""

    iterations: int = 20  #: SLSQP iterations per round
    rounds: int = 4  #: rounds at most
    tolerance: float = 1e-4  #: a round improving J by less than this (relative) ends the schedule


@dataclass(frozen=True, eq=False)
class Plan:
    """The best feasible excitation found for one horizon from one state."""

    excitation: Excitation  #: the task's frequency and amplitude; u at the motion's time t (t0 <= t <= t0 + T)
    J: float  #: mu J1 + (1 - mu) J2 over the horizon from the start state
    J1: float  #: effort over the horizon
    J2: float  #: tracking over the horizon
    previous_cost: float  #: J of the previous excitation over the same horizon from the same state
    start_time: float  #: t0, s: where on the motion (theta_d's phase) the horizon begins
    horizon: float  #: T, s
    rounds: int  #: SLSQP rounds run
    sqp_iterations: int
    simulations: int  #: forward runs (a gradient or a Jacobian counts one)
    constraint_violation: float  #: max excursion of u outside [0, 1] on the 10x finer grid
    converged: bool  #: the rounds ended by their schedule (False: the deadline stopped them)
    seconds: float  #: wall time, s
    #: J of the plan and of the previous excitation over ``judge_horizon`` from the same state (NaN if not judged)
    judged: tuple[float, float] = (math.nan, math.nan)
    #: judged no better than the previous excitation: ``excitation`` is the previous one (J, J1 and J2 stay the
    #: optimized plan's over the horizon; ``judged`` says why it was not kept)
    kept_previous: bool = False


def replan(plant: Plant, task: Task, previous: Excitation, start: State, deadline_s: float, *,
           start_time: float = 0.0, horizon: float | None = None, settings: ReplanSettings | None = None,
           cancel: threading.Event | None = None, judge_horizon: float | None = None) -> Plan:
    """The best feasible plan for ``task`` over [start_time, start_time + horizon] (s; default one period)
    from ``start``, warm-started at ``previous`` (any frequency: its coefficients are reused as a shape
    over one period, like :func:`~finger_tap.optim.optimize`'s ``initial``), returned within about
    ``deadline_s`` seconds of the call. Raises :class:`~finger_tap.optim.Cancelled` if ``cancel`` is set.

    With ``judge_horizon`` (s, longer than ``horizon``) the plan is kept only if playing it for that
    long from ``start`` costs less than playing ``previous`` (a plan best over its own horizon may
    leave the finger where the periods after it cost more: with none of that judged, one-period
    re-plans drove the live finger from 0.5 to 59 deg RMS); otherwise the plan is ``previous``.
    """
    clock = time.perf_counter()
    with _BLAS.limit(limits=1, user_api="blas"):  # small dense algebra: see optimize
        plan = _replan(plant, task, previous, start, clock + float(deadline_s), clock, start_time, horizon,
                       settings or ReplanSettings(), cancel)
        if judge_horizon is None:
            return plan
        judge = BatchSimulator(plant, task, start, start_time, float(judge_horizon))
        candidates = np.stack([plan.excitation.linear, previous.linear])  # what the generator would play
        J_plan, J_previous = (float(v) for v in judge.costs(candidates)[2])
        kept = not J_plan < J_previous
        return replace(plan, excitation=previous if kept else plan.excitation, judged=(J_plan, J_previous),
                       kept_previous=kept, seconds=time.perf_counter() - clock)


def _replan(plant: Plant, task: Task, previous: Excitation, start: State, deadline: float, clock: float,
            start_time: float, horizon: float | None, s: ReplanSettings, cancel: threading.Event | None) -> Plan:
    deadline_s = deadline - clock
    if previous.order != task.fourier_order:
        raise InputError(f"previous excitation has order {previous.order}, task.fourier_order is {task.fourier_order}")
    if not (deadline_s > 0.0):
        raise InputError(f"deadline_s must be a positive time in s, got {deadline_s!r}")
    if not start.is_finite():
        raise InputError(f"start state must be finite, got {start!r}")
    order = task.fourier_order
    horizon = task.period if horizon is None else float(horizon)
    objective = Objective(plant, task, cancel, start=start, start_time=start_time, t_end=horizon)
    search = LocalSearch(objective, repair(previous.linear, order).ravel(), constraint_matrix(order),
                         constraint_matrix(order, FINE_FACTOR), iterations=s.iterations, rounds=s.rounds,
                         tolerance=s.tolerance, relaxed=True)
    stop = deadline - RESERVE * float(deadline_s)  # the last iteration, projection and evaluation fit after it
    give_up = deadline - EVALUATION_RESERVE * float(deadline_s)  # a projection not done by then is dropped
    while not search.done and time.perf_counter() < stop:
        search.round(deadline=stop, give_up=give_up)
    x = search.best_x.reshape(2, -1)
    J1, J2, J = (float(v[0]) for v in objective.terms(search.best_x))
    return Plan(
        excitation=Excitation.from_linear(task.frequency, x, task.amplitude), J=J, J1=J1, J2=J2,
        previous_cost=float(search.start_J), start_time=float(start_time), horizon=horizon,
        rounds=search.rounds_run, sqp_iterations=search.sqp_iterations, simulations=objective.simulations,
        constraint_violation=bound_violation(x, period_grid(order, FINE_FACTOR)), converged=search.done,
        seconds=time.perf_counter() - clock,
    )


def load_replan_kernels(plant: Plant, task: Task) -> float:
    """Load (or, on a cold numba cache, compile) every kernel a re-plan runs, by one small re-plan with time to
    spare, before a closed loop's first deadline (compiled inside a re-plan, they took 26 s of a 0.45 s budget);
    its wall time, s."""
    clock = time.perf_counter()
    series = np.zeros(2 * task.fourier_order + 1)
    series[0] = 0.4  # u = 0.2 for both muscles: a plan in the bounds
    excitation = Excitation(task.frequency, series, series.copy(), task.amplitude)
    start = task.start_state(plant, excitation)
    replan(plant, task, excitation, start, 600.0, settings=ReplanSettings(iterations=2, rounds=1),
           horizon=task.period, judge_horizon=2 * task.period)
    return time.perf_counter() - clock
