"""The study's steady-state part: the periodic optimum at every sweep frequency, continued upward, resumable.

From the sweep's first frequency up, each frequency's periodic optimum
(:func:`~finger_tap.optim.periodic.optimize_periodic`, continued from the previous one's)
is set beside the transient optimum it started from: the cycle that one settles on when
played on, both cycles' Floquet multipliers, and 60 s of open-loop play of each, tracked per
1 s window. Past the sweep's last frequency the sweep goes on in its steps while the last
cycle is unsaturated and stable (largest |multiplier| < 1), up to :data:`HIGHEST`: where the
steady rhythm ends shows. Each record is written to study.json at once (``steady``), so an
interrupted study resumes; a different plan starts this part afresh.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from finger_tap.model import Excitation, Plant, State, TimeGrid
from finger_tap.optim.case_metrics import recorded_solution
from finger_tap.optim.criteria import saturated
from finger_tap.optim.cycle import CycleError, PeriodMap
from finger_tap.optim.floquet import stability
from finger_tap.optim.periodic import PeriodicSettings, PeriodicSolution, optimize_periodic
from finger_tap.optim.records import CaseRecord, StudyResults
from finger_tap.optim.schedule import STEADY_CHAIN, Solve
from finger_tap.optim.steady_records import SteadyRecord, SteadyResults
from finger_tap.optim.study import StudyPlan
from finger_tap.optim.task import Task
from finger_tap.optim.tracking import rms_per_window

#: The continued sweep stops here at the latest, Hz.
HIGHEST = 12.0
#: Open-loop play of each optimum, s, tracked per WINDOW.
PLAY = 60.0
WINDOW = 1.0


@dataclass(frozen=True)
class SteadyPlan:
    """The frequencies and budget of the steady-state part."""

    frequencies: tuple[float, ...]  #: Hz, the study's sweep
    step: float  #: Hz, of the continuation past the sweep
    highest: float  #: Hz, where the continuation stops at the latest
    amplitude: float  #: rad
    quick: bool
    settings: PeriodicSettings

    @classmethod
    def make(cls, study: StudyPlan) -> SteadyPlan:
        """The study's sweep, continued upward in its steps (the quick study: its sweep, no continuation)."""
        settings = PeriodicSettings.quick() if study.quick else PeriodicSettings()
        settings = dataclasses.replace(settings, solve=study.settings)
        frequencies = study.frequencies
        step = float(np.diff(frequencies).min()) if len(frequencies) > 1 else 0.5
        return cls(frequencies, step, frequencies[-1] if study.quick else HIGHEST, study.amplitude, study.quick,
                   settings)

    def describe(self) -> dict[str, Any]:
        """As study.json keeps it (a rerun resumes only an identical plan)."""
        return {"frequencies": list(self.frequencies), "step": self.step, "highest": self.highest,
                "amplitude": self.amplitude, "quick": self.quick, "seed": self.settings.solve.seed}

    def next_frequency(self, done: list[SteadyRecord]) -> float | None:
        """The next frequency to solve: the sweep's in order, then upward while the last is unsaturated and stable."""
        solved = [r.frequency for r in done]
        for f in self.frequencies:
            if not any(math.isclose(f, g) for g in solved):
                return f
        last = done[-1]
        following = round(last.frequency + self.step, 9)
        if following > self.highest + 1e-9 or saturated(last.max_u) or not last.stable:
            return None
        return following


def open_loop_rms(plant: Plant, task: Task, excitation: Excitation, start: State | None) -> np.ndarray:
    """Tracking RMS (deg) per :data:`WINDOW` of :data:`PLAY` s of open-loop play from ``start`` (None: the task's).

    On the period map's own step (every step an output), over whole periods: a periodic optimum's
    start is a fixed point of exactly this integrator (on the plain 0.5 ms grid of a 60 s run the
    cycle moves by the integrator's error, which its multiplier near 1 amplifies: 0.515 to 0.518 deg
    at 6 Hz, docs/STEADY_STATE.md).
    """
    steps = TimeGrid.make(task.period, plant.simulation.time_step).n_steps
    run = task.simulate(plant, excitation, start=start, t_end=round(PLAY * task.frequency) * task.period,
                        dt_out=task.period / steps)
    return np.degrees(rms_per_window(run.t, run.theta - run.theta_desired, WINDOW)[1])


def steady_record(plant: Plant, task: Task, solution: PeriodicSolution) -> SteadyRecord:
    """One periodic solve's record: its costs and stability, the transient optimum's settled cycle, 60 s of play."""
    transient = solution.transient.excitation
    settled_start = task.simulate(plant, transient, t_end=3 * task.period).state(-1).array
    try:
        settled = PeriodMap(plant, task).cycle(transient.linear, settled_start)
    except CycleError:  # it settles on no cycle (recorded as 0, 0)
        settled_cost, settled_multiplier = 0.0, 0.0
    else:
        run = task.simulate(plant, transient, start=State(settled.start), t_end=task.period)
        settled_cost = float(task.cost(run.effort, run.tracking))
        settled_multiplier = stability(settled, task.period).largest
    bounds = solution.excitation.bounds()
    s = solution.stability
    return SteadyRecord(
        frequency=task.frequency, amplitude=task.amplitude, J=solution.J, J1=solution.J1, J2=solution.J2,
        transient_cost=solution.transient.J, transient_effort=solution.transient.J1,
        transient_tracking=solution.transient.J2,
        settled_cost=settled_cost, settled_multiplier=settled_multiplier,
        largest_multiplier=s.largest, recovery_time=s.recovery_time if s.stable else 0.0,
        max_u_flexor=float(bounds[0, 1]), max_u_extensor=float(bounds[1, 1]),
        periodicity_error=solution.periodicity_error, solve_seconds=solution.solve_seconds,
        moduli=tuple(float(abs(m)) for m in s.multipliers),
        transient_rms_deg=tuple(open_loop_rms(plant, task, transient, None).tolist()),
        periodic_rms_deg=tuple(open_loop_rms(plant, task, solution.excitation, solution.start).tolist()),
        flexor=tuple(solution.excitation.flexor.tolist()), extensor=tuple(solution.excitation.extensor.tolist()),
        start=tuple(solution.start.array.tolist()),
    )


def solve_steady(plant: Plant, task: Task, plan: SteadyPlan, frequency: float, below: SteadyRecord | None,
                 sweep_case: CaseRecord | None) -> SteadyRecord | str:
    """The record at ``frequency``: the periodic optimum continued from ``below`` (the previous frequency's record),
    its starts the sweep's case there (solved here where the sweep has none); or, where no start has a steady
    cycle, the reason (the steady sweep ends there)."""
    case_task = task.replace(frequency=frequency, amplitude=plan.amplitude)
    try:
        solution = optimize_periodic(plant, case_task, settings=plan.settings,
                                     initial=None if below is None else below.excitation(),
                                     transient=None if sweep_case is None else recorded_solution(sweep_case))
    except CycleError as exc:
        return f"{exc}: the steady sweep ends here"
    return steady_record(plant, case_task, solution)


class SteadyCycles:
    """The steady-state part as a part of :func:`~finger_tap.optim.schedule.run_parts`: one frequency at a time (each
    continues from the one below), ready once the sweep's case at it is solved (where the sweep has it)."""

    name = "steady state"

    def __init__(self, plant: Plant, task: Task, plan: SteadyPlan, results: StudyResults, say: Callable[[str], None]):
        self.plant, self.task, self.plan, self.results = plant, task, plan, results
        part = results.steady
        if part is None or part.plan != plan.describe():
            if part is not None:
                say("steady state: the stored part has another plan; starting it afresh")
            part = results.steady = SteadyResults(plan.describe())
        self.part = part
        self.done = len(part.records)
        self._running = False
        self._ended = False

    def left(self) -> int:
        """The sweep's frequencies not solved, less the one running; past the sweep (decided as each is done), the
        next one while none runs."""
        if self._ended:
            return 0
        solved = [r.frequency for r in self.part.records]
        unsolved = sum(not any(math.isclose(f, g) for g in solved) for f in self.plan.frequencies)
        if unsolved:
            return unsolved - self._running
        return 0 if self._running or self._next() is None else 1

    def _next(self) -> float | None:
        return self.plan.next_frequency(self.part.records)

    def ready(self) -> list[Solve]:
        if self._running or self._ended:
            return []
        frequency = self._next()
        if frequency is None:
            self._ended = True
            return []
        in_sweep = any(math.isclose(frequency, f) for f in self.plan.frequencies)
        sweep_case = self.results.at("sweep", frequency)
        if in_sweep and sweep_case is None:
            return []
        below = [r for r in self.part.records if r.frequency < frequency]
        label = f"steady state {frequency:g} Hz" + (f" (from {below[-1].frequency:g} Hz's cycle)" if below else "")
        self._running = True
        return [Solve(key=f"steady {frequency:g} Hz", label=label, function=solve_steady,
                      arguments=(self.plant, self.task, self.plan, frequency, below[-1] if below else None, sweep_case),
                      take=self._take, priority=STEADY_CHAIN)]

    def _take(self, result: SteadyRecord | str) -> str:
        self._running = False
        if isinstance(result, str):
            self._ended = True
            return result
        self.part.add(result)
        return (f"J = {result.J:.4g} (transient {result.transient_cost:.4g}, settles at {result.settled_cost:.4g}), "
                f"largest |multiplier| {result.largest_multiplier:.4f}, max u {result.max_u:.3f}, "
                f"{result.solve_seconds:.1f} s solve")
