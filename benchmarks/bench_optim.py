"""Optimizer: one frequency's solve (2, 4, 6, 7 Hz, median of 3 seeds), the sweep, the global stage, 5x-budget quality.

Targets (issue 14): <= 2 s median per frequency from scratch, all starts included, with J within
0.1 % of the optimum before exact gradients (``BEFORE``, same seed) or lower; the sweep as the
study solves it; J with and without the global stage across the sweep; (issue 3) a run with 5x
the search budget improves J by <= 1 % at 2, 6 and 7 Hz. Timings are wall-clock on this machine
and include whatever else is running on it: each line quotes the load average.
"""

from __future__ import annotations

import dataclasses
import os
import statistics
import tempfile
import time
from pathlib import Path

from finger_tap.model import default_plant
from finger_tap.optim import BatchSimulator, SolveSettings, default_task, optimize
from finger_tap.optim.guess import feedforward_guess
from finger_tap.optim.records import StudyResults
from finger_tap.optim.schedule import run_parts
from finger_tap.optim.study import FourierCases, StudyPlan
from finger_tap.population.runner import dask_client

#: J of seeds 0, 1, 2 by the solver before exact gradients (main at 9730934, finite differences).
BEFORE = {
    2.0: (4.50004e-4, 4.50368e-4, 4.49412e-4),
    4.0: (2.248001e-3, 2.248000e-3, 2.248001e-3),
    6.0: (1.0789628e-2, 1.0789593e-2, 1.0789637e-2),
    7.0: (1.9488492e-2, 2.1624169e-2, 1.9488516e-2),
}


def _load() -> str:
    return f"{os.getloadavg()[0]:.2f}"


def _reference_ms() -> float:
    """Median ms of one 2 Hz simulation (3 cycles, one set): the machine's speed at the time.

    On this shared 2-core VM the same solve took from 1.3 to 2.7 s within an hour at load 1
    (docs/OPTIMIZATION.md); the load average does not show it, this figure does.
    """
    plant, task = default_plant(), default_task().replace(frequency=2.0)
    simulator = BatchSimulator(plant, task)
    guess = feedforward_guess(plant, task).linear[None]
    times = []
    for _ in range(40):
        start = time.perf_counter()
        simulator.costs(guess)
        times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times)


def solve(frequency: float, settings: SolveSettings | None = None, initial=None):
    return optimize(default_plant(), default_task().replace(frequency=frequency), settings=settings,
                    initial=initial)


def per_frequency(frequencies=(2.0, 4.0, 6.0, 7.0), seeds=(0, 1, 2)) -> None:
    solve(2.0, SolveSettings.quick())  # JIT warm
    for f in frequencies:
        load, reference = _load(), _reference_ms()
        runs = [solve(f, SolveSettings(seed=s)) for s in seeds]
        seconds = [r.solve_seconds for r in runs]
        change = [100 * (r.J / b - 1) for r, b in zip(runs, BEFORE[f], strict=True)]
        print(f"{f:g} Hz: median {statistics.median(seconds):.2f} s (runs {', '.join(f'{s:.2f}' for s in seconds)}) "
              f"[target <= 2 s]; J {', '.join(f'{r.J:.7g}' for r in runs)}, vs before "
              f"{', '.join(f'{c:+.3f} %' for c in change)} [target <= +0.1 %]; simulations "
              f"{', '.join(str(r.simulations) for r in runs)}; load {load} -> {_load()}; one 2 Hz simulation "
              f"{reference:.2f} ms before, {_reference_ms():.2f} ms after", flush=True)


def _sweep_plan(settings: SolveSettings) -> StudyPlan:
    plan = StudyPlan.make(default_task())
    return StudyPlan(plan.frequencies, (), (), (), plan.amplitude, plan.small_amplitude_fraction, False, settings)


def sweep(settings: SolveSettings | None = None, label: str = "sweep") -> dict[float, float]:
    """The study's sweep (continuation included); returns J per frequency."""
    plan = _sweep_plan(settings or SolveSettings())
    load = _load()
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        results, path = StudyResults(plan.describe()), Path(tmp) / "study.json"
        with dask_client() as client:  # as `finger-tap study` runs it: one single-threaded worker per core
            run_parts(client, [FourierCases(default_plant(), default_task(), plan, results)], results, path,
                      lambda line: None)
        wall = time.perf_counter() - start
    print(f"{label}, {len(results.cases['sweep'])} frequencies: {wall:.1f} s wall; load {load} -> {_load()}",
          flush=True)
    return {r.frequency: r.J for r in results.cases["sweep"]}


def global_stage() -> None:
    """J across the sweep with and without the global stage (continuation and the guess as starts)."""
    with_it = sweep(label="sweep with the global stage")
    without = sweep(dataclasses.replace(SolveSettings(), global_evaluations=0), "sweep without the global stage")
    for f in with_it:
        change = 100 * (without[f] / with_it[f] - 1)
        print(f"  {f:g} Hz: J {with_it[f]:.6g} with, {without[f]:.6g} without ({change:+.2f} %)")


def quality(frequencies=(2.0, 6.0, 7.0), factor: int = 5) -> None:
    for f in frequencies:
        base = solve(f)
        # 5x every budget knob (CMA-ES evaluations, starts, rounds per start); the larger run
        # contains the default one (same seed), see SolveSettings.scaled
        big = solve(f, SolveSettings().scaled(factor))
        gain = (base.J - big.J) / base.J
        print(f"{f:g} Hz: J {base.J:.7g} ({base.solve_seconds:.1f} s) -> {factor}x budget {big.J:.7g} "
              f"({big.solve_seconds:.1f} s): improvement {100 * gain:.2f} %  [target <= 1 %]; load {_load()}",
              flush=True)


def main() -> None:
    per_frequency()
    global_stage()
    quality()


if __name__ == "__main__":
    main()
