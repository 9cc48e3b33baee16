"""Forward simulator: accuracy, single-run and batched speed, CLI cold/warm start, convergence table."""

from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from finger_tap.model import default_plant, load_coefficients
from finger_tap.model.convergence import format_table, step_refinement
from finger_tap.optim import BatchSimulator, default_task

DATA = Path(__file__).resolve().parents[1] / "test" / "data"


def _median_seconds(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _cli_start_seconds(cache_dir: str, out: Path) -> float:
    exe = shutil.which("finger-tap", path=str(Path(sys.executable).parent))
    start = time.perf_counter()
    subprocess.run([exe, "simulate", "--coefficients", str(DATA / "coefficients_2hz.yaml"), "--out", str(out)],
                   check=True, capture_output=True, env={**os.environ, "NUMBA_CACHE_DIR": cache_dir})
    return time.perf_counter() - start


def main() -> None:
    plant = default_plant()
    exc = load_coefficients(DATA / "coefficients_2hz.yaml")
    task = default_task().matching(exc)
    start = task.start_state(plant, exc)

    rows = step_refinement(plant, exc, start, task.duration, task.reference(), steps=(plant.simulation.time_step,))
    print(f"accuracy at 2 Hz, default step {plant.simulation.time_step * 1e3:g} ms: "
          f"max |theta - theta_ref| = {rows[0]['theta_error']:.2e} rad (target 1e-5), "
          f"|J1, J2 - ref| = {rows[0]['cost_error']:.1e}")

    task.simulate(plant, exc)
    single = _median_seconds(lambda: task.simulate(plant, exc), 200)
    print(f"simulate(): 3 cycles at 2 Hz (1.5 s simulated), full trajectory: median {single * 1e3:.3f} ms "
          "(target <= 2 ms)")

    batch = BatchSimulator(plant, task)
    one = exc.linear[None]
    sets = np.repeat(one, 31, axis=0) + np.random.default_rng(0).normal(0, 1e-6, (31, 2, 15))
    batch.costs(one)
    cost_one = _median_seconds(lambda: batch.costs(one), 100)
    cost_31 = _median_seconds(lambda: batch.costs(sets), 40)
    print(f"BatchSimulator.costs: 1 set {cost_one * 1e3:.3f} ms; 31 sets {cost_31 * 1e3:.2f} ms "
          f"= {cost_31 / 31 * 1e3:.3f} ms per set ({cost_31 / (31 * single):.2f} x 31 single simulate() runs, "
          f"target <= 1; {os.cpu_count()} cores)")

    with tempfile.TemporaryDirectory() as cache:
        out = Path(cache) / "t.csv"
        cold = _cli_start_seconds(cache, out)
        warm = statistics.median(_cli_start_seconds(cache, out) for _ in range(3))
    print(f"`finger-tap simulate` whole process: cold (empty numba cache) {cold:.2f} s, warm (cached) {warm:.2f} s")

    for frequency in (2, 6):
        e = load_coefficients(DATA / f"coefficients_{frequency}hz.yaml")
        print(f"\nstep refinement at {frequency} Hz (reference step 1/64 ms):")
        t = default_task().matching(e)
        print(format_table(step_refinement(plant, e, t.start_state(plant, e), t.duration, t.reference())))


if __name__ == "__main__":
    main()
