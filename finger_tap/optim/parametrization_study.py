"""The parametrization comparison inside ``finger-tap study``: Fourier series against free excitations.

Issue 15. The same problem both ways (the task's 3 cycles from its start, the same J, the
same bounds on u): the study's sweep gives the order-7 Fourier optima; this module adds,
each record written to study.json at once (so an interruption keeps it and a rerun
resumes, as the cases do):

1. **free**: at every sweep frequency, the free-control optimum (Hermite-Simpson
   collocation with mesh refinement, :func:`~finger_tap.optim.free_control.optimize_free`),
   replayed by the simulator: its J is the result;
2. **orders**: at :data:`ORDER_FREQUENCIES`, the Fourier optimum at the other orders of
   :data:`ORDERS`, each continued from its neighbour order's optimum (the study's own
   order: the sweep's record): a higher order from the next lower one with zero harmonics
   added (the same excitation, so its J cannot end above that order's, up to the repair
   onto the bounds on the higher order's denser grid), a lower one from the next higher
   one truncated;
3. **warm starts**: at :data:`WARM_START_FREQUENCIES`, the Fourier solve at the study's
   order started from the free optimum projected onto the Fourier basis (least squares
   over the 3 cycles: the cycle-mean waveform's first K harmonics) *alone* (no
   feed-forward guess), against the sweep's optimum (continued from neighbouring
   frequencies). Where it ends lower, the comparison takes it as the Fourier optimum
   (:func:`~finger_tap.optim.parametrization_report.best_fourier`).

The Fourier solves of parts 2 and 3 use :meth:`SolveSettings.quick` (one start, 140 CMA-ES
evaluations, 3 SQP rounds of 25 iterations), not the sweep's budget: the study's time
budget allows no more (docs/COLLOCATION.md has the measurement at the full budget).

The quick study runs a small version (quick meshes, two orders and one warm start at 6 Hz).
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

from finger_tap.model import Excitation, Plant
from finger_tap.model.excitation import fourier_basis
from finger_tap.optim.case_metrics import case_record
from finger_tap.optim.feasibility import repair
from finger_tap.optim.free_control import FreeSolution, MeshSettings, optimize_free
from finger_tap.optim.guess import feedforward_guess
from finger_tap.optim.parametrization_records import FreeRecord, ParametrizationResults, WarmStart, order_of
from finger_tap.optim.records import CaseRecord, StudyFileError, StudyResults, backup
from finger_tap.optim.schedule import OTHERS, Solve, chain_lengths
from finger_tap.optim.solve import Solution, SolveSettings, optimize
from finger_tap.optim.study import REFERENCE_TENSION, Case, StudyPlan
from finger_tap.optim.task import Task

#: Fourier orders of the order study (the study's own order among them is the sweep's).
ORDERS = (3, 5, 7, 9, 11)
#: Frequencies of the order study, Hz (those in the sweep).
ORDER_FREQUENCIES = (4.0, 6.0, 7.0)
#: Frequencies of the warm-start measurement, Hz (those in the sweep).
WARM_START_FREQUENCIES = (4.0, 6.0, 7.0)
#: The quick study's: two orders and one warm start at 6 Hz.
QUICK_ORDERS = (5, 7, 9)
QUICK_FREQUENCIES = (6.0,)
#: Samples per period of the projection onto the Fourier basis (the free optimum is interpolated onto them).
PROJECTION_SAMPLES = 1000


@dataclass(frozen=True)
class ParametrizationPlan:
    """What the comparison solves, derived from the study's plan and task."""

    frequencies: tuple[float, ...]  #: Hz, free optima: the study's sweep
    amplitude: float  #: rad
    base_order: int  #: the study's Fourier order (the sweep's records)
    orders: tuple[int, ...]  #: the order study's other orders
    order_frequencies: tuple[float, ...]  #: Hz
    warm_start_frequencies: tuple[float, ...]  #: Hz
    mesh: MeshSettings  #: of the free solves
    fourier_settings: SolveSettings  #: of the order study's and the warm starts' Fourier solves
    quick: bool

    @classmethod
    def make(cls, study: StudyPlan, task: Task) -> ParametrizationPlan:
        """The comparison for ``study`` (its sweep, amplitude, settings and quickness) at ``task``'s order."""
        sweep = study.frequencies
        orders, order_f, warm_f = ((QUICK_ORDERS, QUICK_FREQUENCIES, QUICK_FREQUENCIES) if study.quick
                                   else (ORDERS, ORDER_FREQUENCIES, WARM_START_FREQUENCIES))

        def in_sweep(frequencies: tuple[float, ...]) -> tuple[float, ...]:
            return tuple(f for f in frequencies if any(math.isclose(f, g) for g in sweep))

        return cls(sweep, study.amplitude, task.fourier_order,
                   tuple(k for k in orders if k != task.fourier_order), in_sweep(order_f), in_sweep(warm_f),
                   MeshSettings.quick() if study.quick else MeshSettings(),
                   dataclasses.replace(SolveSettings.quick(), seed=study.settings.seed), study.quick)

    def describe(self) -> dict[str, Any]:
        """The plan as stored in study.json (a rerun resumes only an identical plan)."""
        return {
            "frequencies": list(self.frequencies), "amplitude": self.amplitude, "base_order": self.base_order,
            "orders": list(self.orders), "order_frequencies": list(self.order_frequencies),
            "warm_start_frequencies": list(self.warm_start_frequencies),
            "mesh": dataclasses.asdict(self.mesh), "fourier_settings": dataclasses.asdict(self.fourier_settings),
            "quick": self.quick,
        }

    def steps(self) -> list[Step]:
        """Every solve, in order: free optima, then per frequency the higher orders upward and the lower
        ones downward (each continues from the last), then the warm starts (they need the free optima)."""
        above = sorted(k for k in self.orders if k > self.base_order)
        below = sorted((k for k in self.orders if k < self.base_order), reverse=True)
        return [
            *(Step("free", f) for f in self.frequencies),
            *(Step("order", f, k) for f in self.order_frequencies for k in above + below),
            *(Step("warm start", f) for f in self.warm_start_frequencies),
        ]


@dataclass(frozen=True)
class Step:
    """One solve of the comparison."""

    kind: str  #: "free", "order" or "warm start"
    frequency: float  #: Hz
    order: int | None = None  #: Fourier order, for "order"

    def done(self, part: ParametrizationResults) -> bool:
        """Whether ``part`` already holds this step's record."""
        if self.kind == "free":
            return part.free_at(self.frequency) is not None
        if self.kind == "order":
            return part.order_at(self.frequency, self.order) is not None
        return part.warm_start_at(self.frequency) is not None

    def label(self) -> str:
        """Human-readable name for progress lines."""
        return f"{self.kind} {self.frequency:g} Hz" + (f", order {self.order}" if self.order else "")


def free_record(solution: FreeSolution) -> FreeRecord:
    """The study's record of a free-control optimum."""
    replay, mesh = solution.replay, solution.mesh
    error = replay.theta - replay.theta_desired
    peak = solution.excitation.u.max(axis=0)
    u = np.clip(mesh.u, 0.0, 1.0)
    task = solution.problem.task
    return FreeRecord(
        frequency=float(task.frequency), amplitude=float(task.amplitude), J=solution.cost,
        J1=float(replay.effort), J2=float(replay.tracking), J_collocation=float(mesh.J),
        max_u_flexor=float(peak[0]), max_u_extensor=float(peak[1]),
        rms_error_deg=math.degrees(float(np.sqrt(np.mean(error**2)))),
        max_theta_difference=solution.theta_difference, max_theta_difference_fine_step=solution.theta_difference_fine,
        intervals=mesh.intervals, iterations=sum(m.iterations for m in solution.meshes),
        mesh_converged=solution.mesh_converged, ipopt_status=mesh.status, solve_seconds=solution.solve_seconds,
        t=tuple(mesh.t.tolist()), u_flexor=tuple(u[:, 0].tolist()), u_extensor=tuple(u[:, 1].tolist()),
    )


def fourier_projection(record: FreeRecord, task: Task) -> Excitation:
    """The free optimum's excitation projected onto ``task``'s Fourier basis, repaired onto [0, 1].

    Least squares over the record's whole horizon (the task's cycles), interpolated
    linearly onto :data:`PROJECTION_SAMPLES` uniform samples per period: the series of the
    cycles' mean waveform, truncated at order K.
    """
    t_record = np.asarray(record.t)
    t = np.arange(PROJECTION_SAMPLES * task.cycles) / (PROJECTION_SAMPLES * task.frequency)
    u = np.column_stack([np.interp(t, t_record, record.u_flexor), np.interp(t, t_record, record.u_extensor)])
    linear, *_ = np.linalg.lstsq(fourier_basis(task.frequency, t, task.fourier_order), u, rcond=None)
    return Excitation.from_linear(task.frequency, repair(linear.T, task.fourier_order), task.amplitude)


def with_order(excitation: Excitation, order: int) -> Excitation:
    """The same series at another order: harmonics above ``order`` dropped, or zero ones added."""
    k = excitation.order
    linear = excitation.linear
    keep = min(k, order)
    out = np.zeros((2, 2 * order + 1))
    out[:, 0] = linear[:, 0]
    out[:, 1 : 1 + keep] = linear[:, 1 : 1 + keep]
    out[:, 1 + order : 1 + order + keep] = linear[:, 1 + k : 1 + k + keep]
    return Excitation.from_linear(excitation.frequency, out, excitation.amplitude)


def order_start(results: StudyResults, part: ParametrizationResults, frequency: float, order: int,
                base_order: int) -> CaseRecord:
    """The optimum an order's solve continues from: the nearest solved order between it and the base order
    (the base order's: the sweep's record)."""
    between = range(order - 1, base_order, -1) if order > base_order else range(order + 1, base_order)
    for k in between:
        record = part.order_at(frequency, k)
        if record is not None:
            return record
    return results.at("sweep", frequency)


def _record(plant: Plant, task: Task, solution: Solution) -> CaseRecord:
    return case_record(plant, task, solution, mass_scale=1.0, specific_tension=REFERENCE_TENSION)


def solve_free(plant: Plant, task: Task, plan: ParametrizationPlan, frequency: float) -> FreeRecord:
    """The record of the free-control solve at ``frequency`` (it reads and writes nothing shared)."""
    plant, task = Case("sweep", frequency, plan.amplitude).problem(plant, task)
    return free_record(optimize_free(plant, task, settings=plan.mesh))


def free_summary(record: FreeRecord) -> str:
    """One line on a free solve."""
    return (f"J = {record.J:.4g} (collocation {record.J_collocation:.4g}), {record.intervals} intervals, "
            f"IPOPT {record.ipopt_status}, mesh test {'passed' if record.mesh_converged else 'FAILED'}, "
            f"{record.solve_seconds:.1f} s")


def solve_order(plant: Plant, task: Task, plan: ParametrizationPlan, step: Step,
                start: CaseRecord) -> tuple[CaseRecord, str]:
    """An order step's record, continued from ``start`` (:func:`order_start`), and a line on it."""
    plant, task = Case("sweep", step.frequency, plan.amplitude).problem(plant, task)
    task = task.replace(fourier_order=step.order)
    solution = optimize(plant, task, settings=plan.fourier_settings, initial=with_order(start.excitation(), step.order))
    record = _record(plant, task, solution)
    return record, f"J = {record.J:.4g} (from order {order_of(start)}: {start.J:.4g}), {record.solve_seconds:.1f} s"


def solve_warm_start(plant: Plant, task: Task, plan: ParametrizationPlan, frequency: float, free: FreeRecord,
                     sweep: CaseRecord) -> tuple[WarmStart, str]:
    """The warm start at ``frequency`` from the projection of its free optimum, and a line on it against the sweep's
    optimum there."""
    plant, task = Case("sweep", frequency, plan.amplitude).problem(plant, task)
    projection = fourier_projection(free, task)
    J_projection, J_feedforward = (float(task.cost(r.effort, r.tracking)) for r in
                                   (task.simulate(plant, e) for e in (projection, feedforward_guess(plant, task))))
    solution = optimize(plant, task, settings=plan.fourier_settings, initial=projection, feedforward=False)
    warm = WarmStart(frequency, J_projection, J_feedforward, _record(plant, task, solution))
    return warm, (f"J = {warm.case.J:.4g} from the projection (its own J {J_projection:.4g}, the feed-forward "
                  f"guess's {J_feedforward:.4g}); the sweep's {sweep.J:.4g}, {warm.case.solve_seconds:.1f} s")


def open_part(results: StudyResults, plan: ParametrizationPlan, path: Path, *, overwrite: bool,
              say: Callable[[str], None]) -> ParametrizationResults:
    """The comparison to continue: the file's if it was run with this plan, else a fresh one.

    One of another plan is never dropped silently: an error, unless ``overwrite``, which
    first moves the file aside (``study.json.<time>.bak``).
    """
    fresh = ParametrizationResults(plan.describe())
    old = results.parametrization
    if old is None or old.plan == fresh.plan:
        return old or fresh
    changed = sorted(k for k in set(old.plan) | set(fresh.plan) if old.plan.get(k) != fresh.plan.get(k))
    problem = f"{path} holds a parametrization comparison with another plan (differs in: {', '.join(changed)})"
    if not overwrite:
        raise StudyFileError(f"{problem}; choose another --out, or pass --overwrite to redo it "
                             "(the old file is kept as a .bak)")
    say(f"{problem}: moved to {backup(path)}; redoing the comparison")
    return fresh


class Comparison:
    """The comparison as a part of :func:`~finger_tap.optim.schedule.run_parts`: the free solves ready at once, an
    order once the orders between it and the study's are solved (:func:`order_start` then finds what it had one
    after another) and the sweep's case at its frequency, a warm start once its free optimum and the sweep's case
    are. Opening it takes the stored comparison (:func:`open_part`)."""

    name = "parametrization comparison"

    def __init__(self, plant: Plant, task: Task, plan: ParametrizationPlan, results: StudyResults, path: Path,
                 say: Callable[[str], None], *, overwrite: bool = False):
        self.plant, self.task, self.plan, self.results = plant, task, plan, results
        results.parametrization = open_part(results, plan, path, overwrite=overwrite, say=say)
        steps = plan.steps()
        self._chain = chain_lengths({step: self._within(step, steps) for step in steps})
        self._todo = [step for step in steps if not step.done(results.parametrization)]
        self.done = len(steps) - len(self._todo)

    def left(self) -> int:
        return len(self._todo)

    def _within(self, step: Step, steps: list[Step]) -> list[Step]:
        """The steps of this part that ``step`` continues from: an order the orders between it and the study's,
        a warm start the free optimum at its frequency."""
        if step.kind == "order":
            low, high = sorted((step.order, self.plan.base_order))
            return [s for s in steps if s.kind == "order" and s.frequency == step.frequency and low < s.order < high]
        if step.kind == "warm start":
            return [s for s in steps if s.kind == "free" and s.frequency == step.frequency]
        return []

    def _inputs(self, step: Step) -> tuple | None:
        """What ``step``'s solve takes besides the plant, task and plan, or None while some of it is not solved."""
        part, sweep = self.results.parametrization, self.results.at("sweep", step.frequency)
        if step.kind == "free":
            return (step.frequency,)
        if sweep is None:
            return None
        if step.kind == "order":
            low, high = sorted((step.order, self.plan.base_order))
            if any(part.order_at(step.frequency, k) is None for k in self.plan.orders if low < k < high):
                return None
            return step, order_start(self.results, part, step.frequency, step.order, self.plan.base_order)
        free = part.free_at(step.frequency)
        return None if free is None else (step.frequency, free, sweep)

    def ready(self) -> list[Solve]:
        solves = []
        for step in list(self._todo):
            inputs = self._inputs(step)
            if inputs is None:
                continue
            self._todo.remove(step)
            function = {"free": solve_free, "order": solve_order, "warm start": solve_warm_start}[step.kind]
            solves.append(Solve(key=f"parametrization {step.label()}", label=f"parametrization: {step.label()}",
                                function=function, arguments=(self.plant, self.task, self.plan, *inputs),
                                take=functools.partial(self._take, step.kind), priority=OTHERS + self._chain[step]))
        return solves

    def _take(self, kind: str, result) -> str:
        part = self.results.parametrization
        if kind == "free":
            part.add_free(result)
            return free_summary(result)
        record, line = result
        (part.add_order if kind == "order" else part.add_warm_start)(record)
        return line
