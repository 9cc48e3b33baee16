"""The paper's study: which cases, solved in which order, written incrementally to study.json.

Groups (MODEL.md section 8, issue 3): the frequency ``sweep``; ``mass_50`` (finger
mass and inertia halved, 2 Hz); ``small_amplitude`` (25 % of the amplitude, swept to
at least 10 Hz so the limit shows); ``specific_tension`` (F_max for 35, 50 and 70
N/cm^2 at 6 and 7 Hz; 50 is the sweep's own case). Each solve starts, besides the
feed-forward guess, from a neighbour's optimum (continuation): sweeps solve every
other frequency first, so the ones between continue from the better of both sides. Every finished case
is written at once (atomically), so an interrupted study keeps its work and a rerun
with the same plan resumes where it stopped.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from finger_tap.errors import InputError
from finger_tap.model import Excitation, Plant
from finger_tap.optim.batch import BatchSimulator
from finger_tap.optim.case_metrics import case_record
from finger_tap.optim.records import CaseRecord, StudyFileError, StudyResults, backup
from finger_tap.optim.schedule import OTHERS, SWEEP, Solve, chain_lengths
from finger_tap.optim.solve import SolveSettings, optimize
from finger_tap.optim.task import Task

#: Reference specific tension of the paper's F_max, N/cm^2.
REFERENCE_TENSION = 50.0


@dataclass(frozen=True)
class Case:
    """One optimization of the study."""

    group: str
    frequency: float  #: Hz
    amplitude: float  #: rad
    mass_scale: float = 1.0
    specific_tension: float = REFERENCE_TENSION  #: N/cm^2

    @classmethod
    def of(cls, group: str, record: CaseRecord) -> Case:
        """The case a record was solved for."""
        return cls(group, record.frequency, record.amplitude, record.mass_scale, record.specific_tension)

    def matches(self, record: CaseRecord) -> bool:
        """Whether a study record is this case's result."""
        return all(math.isclose(getattr(record, k), getattr(self, k), rel_tol=1e-9)
                   for k in ("frequency", "amplitude", "mass_scale", "specific_tension"))

    def label(self) -> str:
        """Human-readable name for progress lines."""
        extra = ""
        if self.mass_scale != 1.0:
            extra = f", mass x{self.mass_scale:g}"
        if self.specific_tension != REFERENCE_TENSION:
            extra = f", {self.specific_tension:g} N/cm^2"
        return f"{self.group} {self.frequency:g} Hz, A = {self.amplitude:.4g} rad{extra}"

    def problem(self, plant: Plant, task: Task) -> tuple[Plant, Task]:
        """``plant`` and ``task`` with this case's task and scalings applied."""
        if self.mass_scale != 1.0:
            plant = plant.with_mass_scale(self.mass_scale)
        if self.specific_tension != REFERENCE_TENSION:
            plant = plant.with_specific_tension(self.specific_tension, REFERENCE_TENSION)
        return plant, task.replace(frequency=self.frequency, amplitude=self.amplitude)


@dataclass(frozen=True)
class StudyPlan:
    """The cases and budgets of one study run."""

    frequencies: tuple[float, ...]  #: Hz, the sweep
    small_amplitude_frequencies: tuple[float, ...]  #: Hz
    tension_frequencies: tuple[float, ...]  #: Hz
    tensions: tuple[float, ...]  #: N/cm^2
    amplitude: float  #: rad
    small_amplitude_fraction: float
    quick: bool
    settings: SolveSettings

    @classmethod
    def make(cls, task: Task, *, quick: bool = False, max_frequency: float = 7.5, seed: int = 0) -> StudyPlan:
        """The paper's plan (2 Hz to ``max_frequency`` in 0.5 Hz steps), or a small one with ``quick``."""
        if not (math.isfinite(max_frequency) and 2.0 <= max_frequency <= 20.0):
            raise InputError(f"--max-frequency must be in [2, 20] Hz, got {max_frequency!r}")
        settings = dataclasses.replace(SolveSettings.quick() if quick else SolveSettings(), seed=seed)
        if quick:
            sweep = tuple(f for f in (2.0, 4.0, 6.0, 7.0) if f <= max_frequency)
            return cls(sweep, (4.0, 7.0), (6.0,), (35.0, 50.0, 70.0), task.amplitude, 0.25, True, settings)
        sweep = tuple(float(f) for f in np.arange(2.0, max_frequency + 1e-9, 0.5))
        small = tuple(float(f) for f in np.arange(2.0, max(max_frequency, 10.0) + 1e-9, 0.5))
        tension = tuple(f for f in (6.0, 7.0) if f <= max_frequency)
        return cls(sweep, small, tension, (35.0, 50.0, 70.0), task.amplitude, 0.25, False, settings)

    def cases(self) -> list[Case]:
        """Every case to solve, in solving order."""
        small = self.amplitude * self.small_amplitude_fraction
        return [
            *(Case("sweep", f, self.amplitude) for f in _coarse_first(self.frequencies)),
            Case("mass_50", 2.0, self.amplitude, mass_scale=0.5),
            *(Case("specific_tension", f, self.amplitude, specific_tension=s)
              for f in self.tension_frequencies for s in self.tensions),
            *(Case("small_amplitude", f, small) for f in _coarse_first(self.small_amplitude_frequencies)),
        ]

    def describe(self) -> dict[str, Any]:
        """The plan as stored in study.json (a rerun resumes only an identical plan)."""
        return {
            "frequencies": list(self.frequencies),
            "small_amplitude_frequencies": list(self.small_amplitude_frequencies),
            "tension_frequencies": list(self.tension_frequencies), "tensions": list(self.tensions),
            "amplitude": self.amplitude, "small_amplitude_fraction": self.small_amplitude_fraction,
            "quick": self.quick, "seed": self.settings.seed,
        }


def open_results(path: Path, plan: StudyPlan, *, overwrite: bool, say: Callable[[str], None]) -> StudyResults:
    """The results to continue: the file's if it holds this plan, else fresh ones.

    A file with another plan, or one that cannot be read, is never overwritten silently: it is
    an error, unless ``overwrite``, which first moves it aside (``study.json.<time>.bak``).
    """
    fresh = StudyResults(plan.describe())
    if not path.exists():
        return fresh
    try:
        results = StudyResults.read(path)
    except StudyFileError as exc:
        problem = str(exc)
    else:
        if results.plan == fresh.plan:
            return results
        changed = sorted(k for k in set(results.plan) | set(fresh.plan) if results.plan.get(k) != fresh.plan.get(k))
        problem = f"{path} holds a study with another plan (differs in: {', '.join(changed)})"
    if not overwrite:
        raise StudyFileError(f"{problem}; choose another --out, or pass --overwrite to start afresh "
                             "(the old file is kept as a .bak)")
    say(f"{problem}: moved to {backup(path)}; starting afresh")
    return fresh


def continued_from(case: Case, before: list[Case]) -> list[Case]:
    """The cases ``case`` continues from among ``before`` (those solved before it in the plan's order): in a sweep,
    the nearest frequencies below and above in its group; else the sweep's case at its frequency."""
    if case.group in ("sweep", "small_amplitude"):
        same = sorted((c for c in before if c.group == case.group), key=lambda c: c.frequency)
        below = [c for c in same if c.frequency < case.frequency]
        above = [c for c in same if c.frequency > case.frequency]
        return below[-1:] + above[:1]
    return [c for c in before if c.group == "sweep" and math.isclose(c.frequency, case.frequency)]


def continuation(plant: Plant, task: Task, records: list[CaseRecord]) -> Excitation | None:
    """The neighbour whose waveform (same coefficients, this task's frequency) has the lowest J here."""
    if not records:
        return None
    candidates = [r.excitation() for r in records]
    J = BatchSimulator(plant, task).costs(np.array([c.linear for c in candidates]))[2]
    return candidates[int(np.argmin(J))]


def _coarse_first(frequencies: tuple[float, ...]) -> list[float]:
    """Every other frequency first, then the ones between: those then continue from both sides."""
    return list(frequencies[::2]) + list(frequencies[1::2])


def solve_case(plant: Plant, task: Task, case: Case, neighbours: list[CaseRecord],
               settings: SolveSettings) -> CaseRecord:
    """One case's record, continued from ``neighbours`` (the records of :func:`continued_from`): at the reference
    tension the sweep's own record at that frequency (where the sweep has it), else a solve."""
    if case.group == "specific_tension" and case.specific_tension == REFERENCE_TENSION and neighbours:
        return dataclasses.replace(neighbours[0], specific_tension=REFERENCE_TENSION)
    plant, task = case.problem(plant, task)
    initial = continuation(plant, task, neighbours)
    solution = optimize(plant, task, settings=settings, initial=initial)
    return case_record(plant, task, solution, mass_scale=case.mass_scale, specific_tension=case.specific_tension)


class FourierCases:
    """The study's Fourier cases as a part of :func:`~finger_tap.optim.schedule.run_parts`: each case is ready
    once the cases it continues from (:func:`continued_from`) are in the results."""

    name = "Fourier cases"

    def __init__(self, plant: Plant, task: Task, plan: StudyPlan, results: StudyResults):
        self.plant, self.task, self.plan, self.results = plant, task, plan, results
        cases = plan.cases()
        self._inputs = {case: continued_from(case, cases[:k]) for k, case in enumerate(cases)}
        self._chain = chain_lengths(self._inputs)
        self._todo = [case for case in cases if self._record(case) is None]
        self.done = len(cases) - len(self._todo)

    def _record(self, case: Case) -> CaseRecord | None:
        return next((r for r in self.results.cases[case.group] if case.matches(r)), None)

    def left(self) -> int:
        return len(self._todo)

    def ready(self) -> list[Solve]:
        solves = []
        for case in list(self._todo):
            neighbours = [self._record(c) for c in self._inputs[case]]
            if any(r is None for r in neighbours):
                continue
            self._todo.remove(case)
            solves.append(Solve(key=case.label(), label=case.label(), function=solve_case,
                                arguments=(self.plant, self.task, case, neighbours, self.plan.settings),
                                take=functools.partial(self._take, case),
                                priority=(SWEEP if case.group == "sweep" else OTHERS) + self._chain[case]))
        return solves

    def _take(self, case: Case, record: CaseRecord) -> str:
        self.results.add(case.group, record)
        return (f"J = {record.J:.4g}, rms error {record.rms_error_deg:.2f} deg, "
                f"max u_ext {record.max_u_extensor:.3f}, {record.solve_seconds:.1f} s")
