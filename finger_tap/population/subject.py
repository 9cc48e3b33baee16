"""One subject: its plant, its maximum tapping frequency by bracketing and bisection, and the record of it.

This is the unit of work a Dask worker runs (:func:`evaluate`). Each frequency is one optimal-control
solve (:func:`finger_tap.optim.optimize`, the study's solver and budgets) that also starts from the
optimum of the nearest solved frequency below and above, whichever has the lower J here
(continuation, as the study's sweep does). Besides the headline criterion (first saturation), the
study's tracking criterion is read off the same solves, where it costs nothing: the highest solved
frequency up to which the rms error stays within 10 % of the amplitude, a lower bound when no
solve failed it. The knee of J2 needs an evenly spaced sweep per subject and is not computed.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Any

from finger_tap.errors import InputError
from finger_tap.model import Plant
from finger_tap.optim import criteria
from finger_tap.optim.case_metrics import case_record
from finger_tap.optim.records import CaseRecord
from finger_tap.optim.solve import SolveSettings, optimize
from finger_tap.optim.study import REFERENCE_TENSION, continuation
from finger_tap.optim.task import Task
from finger_tap.population.search import Limit, Probe, SearchSettings, locate
from finger_tap.population.space import ParameterSpace


@dataclass(frozen=True)
class Subject:
    """One row of the design: its index (-1 for the paper's subject), role and parameter values."""

    index: int
    role: str  #: "sample" (a row of the design) or "paper" (every parameter at its reference)
    values: dict[str, float]  #: parameter name -> value, in the parameter's unit


@dataclass(frozen=True)
class Problem:
    """What every subject shares: the base plant and task, the space, and the budgets."""

    base: Plant
    task: Task
    space: ParameterSpace
    solve: SolveSettings
    search: SearchSettings


@dataclass(frozen=True)
class SubjectRecord:
    """What the population table keeps of one subject (one row of subjects.parquet)."""

    subject: int
    role: str
    values: dict[str, float]
    f_max: float | None  #: Hz, highest frequency before the first muscle saturates (bracket's lower end)
    f_saturated: float | None  #: Hz, the bracket's upper end: the lowest frequency found saturated
    censored: str | None  #: "below" / "above" the search range, else None
    saturating_muscle: str | None  #: which muscle(s) reach saturation at f_saturated
    tracking_limit: float | None  #: Hz, the tracking criterion over the solved frequencies
    tracking_lower_bound: bool  #: no solve failed the tracking criterion: its limit is at or above tracking_limit
    J: float | None  #: at f_max
    J2: float | None  #: at f_max
    rms_error_deg: float | None  #: at f_max, deg
    amplitude_ratio: float | None  #: at f_max
    max_u_flexor: float | None  #: at f_max
    max_u_extensor: float | None  #: at f_max
    probe_frequencies: tuple[float, ...] = field(repr=False)  #: Hz, in solving order
    probe_max_u: tuple[float, ...] = field(repr=False)  #: largest u of either muscle, per probe
    solves: int = 0
    simulations: int = 0
    solve_seconds: float = 0.0  #: s, the solves' own wall time
    wall_seconds: float = 0.0  #: s, the whole task on its worker
    cpu_seconds: float = 0.0  #: s, CPU time of the worker process over the task (what a dedicated core would take)
    worker: str = ""  #: which worker ran it
    error: str | None = None  #: why the subject has no result (a plant or task the model refuses)

    #: Fields that vary from run to run (machine and load), not with the seed.
    TIMING = ("solve_seconds", "wall_seconds", "cpu_seconds", "worker")


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().name)
    except (ImportError, ValueError):
        return "local"


def _saturating(record: CaseRecord) -> str:
    names = [m for m in ("flexor", "extensor") if criteria.saturated(getattr(record, f"max_u_{m}"))]
    return "+".join(names)


class _Solver:
    """The subject's solves so far, each continued from its neighbours."""

    def __init__(self, plant: Plant, problem: Problem):
        self.plant, self.problem = plant, problem
        self.records: dict[float, CaseRecord] = {}
        self.simulations = 0
        base = problem.base
        self.mass_scale = plant.finger.mass / base.finger.mass if base.finger.mass > 0 else 1.0
        self.tension = REFERENCE_TENSION * plant.flexor.max_isometric_force / base.flexor.max_isometric_force

    def probe(self, frequency: float) -> Probe:
        task = self.problem.task.replace(frequency=frequency)
        below = [r for f, r in sorted(self.records.items()) if f < frequency][-1:]
        above = [r for f, r in sorted(self.records.items()) if f > frequency][:1]
        solution = optimize(self.plant, task, settings=self.problem.solve,
                            initial=continuation(self.plant, task, below + above))
        self.simulations += solution.simulations
        record = case_record(self.plant, task, solution, mass_scale=self.mass_scale, specific_tension=self.tension)
        self.records[frequency] = record
        return Probe(frequency, record.max_u)


def _record(subject: Subject, limit: Limit, solver: _Solver, wall: float, cpu: float) -> SubjectRecord:
    solved = [solver.records[f] for f in sorted(solver.records)]
    at = solver.records.get(limit.f_max) if limit.f_max is not None else None
    tracking = criteria.tracking(solved)
    failed = any(criteria.tracking([r]) is None for r in solved)  # the criterion of one record: None if it fails
    top = solver.records[limit.f_saturated] if limit.f_saturated is not None else None

    def measure(name: str) -> float | None:
        return None if at is None else float(getattr(at, name))

    return SubjectRecord(
        subject=subject.index, role=subject.role, values=dict(subject.values), f_max=limit.f_max,
        f_saturated=limit.f_saturated, censored=limit.censored,
        saturating_muscle=_saturating(top) if top is not None else None,
        tracking_limit=tracking, tracking_lower_bound=not failed,
        J=measure("J"), J2=measure("J2"), rms_error_deg=measure("rms_error_deg"),
        amplitude_ratio=measure("amplitude_ratio"), max_u_flexor=measure("max_u_flexor"),
        max_u_extensor=measure("max_u_extensor"),
        probe_frequencies=tuple(p.frequency for p in limit.probes), probe_max_u=tuple(p.max_u for p in limit.probes),
        solves=len(limit.probes), simulations=solver.simulations,
        solve_seconds=sum(r.solve_seconds for r in solved), wall_seconds=wall, cpu_seconds=cpu,
        worker=_worker_name())


def failed_record(subject: Subject, error: str, wall: float = 0.0) -> SubjectRecord:
    """The record of a subject the model cannot run (its plant or task refused)."""
    return SubjectRecord(
        subject=subject.index, role=subject.role, values=dict(subject.values), f_max=None, f_saturated=None,
        censored=None, saturating_muscle=None, tracking_limit=None, tracking_lower_bound=False, J=None, J2=None,
        rms_error_deg=None, amplitude_ratio=None, max_u_flexor=None, max_u_extensor=None, probe_frequencies=(),
        probe_max_u=(), wall_seconds=wall, worker=_worker_name(), error=error)


def evaluate(subject: Subject, problem: Problem) -> SubjectRecord:
    """The subject's maximum tapping frequency and what was measured on the way (one Dask task)."""
    tic, cpu = time.perf_counter(), time.process_time()
    try:
        plant = problem.space.plant_for(problem.base, subject.values)
        solver = _Solver(plant, problem)
        limit = locate(solver.probe, problem.search)
    except InputError as exc:  # the plant, task or a simulation the model refuses: a result, not a crash
        return failed_record(subject, str(exc), time.perf_counter() - tic)
    return _record(subject, limit, solver, time.perf_counter() - tic, time.process_time() - cpu)


def describe(problem: Problem) -> dict[str, Any]:
    """The shared problem as run.json keeps it (a resumed run must have the same)."""
    return {"base_plant": problem.base.as_dict(), "task": dataclasses.asdict(problem.task),
            "solve": dataclasses.asdict(problem.solve), "search": dataclasses.asdict(problem.search),
            "space": problem.space.describe()}
