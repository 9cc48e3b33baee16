"""Optimizer: one frequency's solve (2 and 6 Hz, median of 3 seeds), the 12-frequency sweep, 5x-budget quality.

Targets (issue 3): <= 15 s median per frequency, all starts included; <= 3 min for the
sweep 2-7.5 Hz; a run with 5x the search budget improves J by <= 1 % at 2, 6 and 7 Hz.
Timings are wall-clock on this machine and include whatever else is running on it.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path

from finger_tap.model import default_plant
from finger_tap.optim import SolveSettings, default_task, optimize
from finger_tap.optim.study import StudyPlan, run_cases


def solve(frequency: float, settings: SolveSettings | None = None):
    return optimize(default_plant(), default_task().replace(frequency=frequency), settings=settings)


def per_frequency(frequencies=(2.0, 6.0), seeds=(0, 1, 2)) -> None:
    for f in frequencies:
        runs = [solve(f, SolveSettings(seed=s)) for s in seeds]
        seconds = [r.solve_seconds for r in runs]
        print(f"{f:g} Hz: median {statistics.median(seconds):.1f} s (runs {', '.join(f'{s:.1f}' for s in seconds)}); "
              f"J {', '.join(f'{r.J:.6g}' for r in runs)}; starts {runs[0].starts}; "
              f"J spread over starts {', '.join(f'{r.J_spread:.2g}' for r in runs)}  [target <= 15 s]", flush=True)


def sweep() -> None:
    plan = StudyPlan.make(default_task())
    plan = StudyPlan(plan.frequencies, (), (), (), plan.amplitude, plan.small_amplitude_fraction, False,
                     plan.settings)
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        results = run_cases(default_plant(), default_task(), plan, Path(tmp) / "study.json", lambda line: None)
        wall = time.perf_counter() - start
    print(f"sweep {len(results.cases['sweep'])} frequencies: {wall:.0f} s = {wall / 60:.1f} min wall "
          f"(numba threads: {os.environ.get('NUMBA_NUM_THREADS', 'all cores')})  [target <= 3 min]", flush=True)


def quality(frequencies=(2.0, 6.0, 7.0), factor: int = 5) -> None:
    for f in frequencies:
        base = solve(f)
        # 5x every budget knob (CMA-ES evaluations, starts, rounds per start); the larger run
        # contains the default one (same seed), see SolveSettings.scaled
        big = solve(f, SolveSettings().scaled(factor))
        gain = (base.J - big.J) / base.J
        print(f"{f:g} Hz: J {base.J:.6g} ({base.solve_seconds:.0f} s) -> {factor}x budget {big.J:.6g} "
              f"({big.solve_seconds:.0f} s): improvement {100 * gain:.2f} %  [target <= 1 %]", flush=True)


def main() -> None:
    per_frequency()
    sweep()
    quality()


if __name__ == "__main__":
    main()
