"""Population: per-subject time on one core (full, quick), 1 vs 2 worker throughput, Dask overhead, cluster estimate.

Targets (issue 13): throughput with 2 workers >= 1.7x that of 1 worker on this 2-core machine; Dask at
one worker within 5 % of a plain in-process loop over the same subjects; (``--morris90``) the full-mode
Morris run of 8 parameters x 10 trajectories (90 subjects and the paper's) within 45 min on this
machine, and what a 64-core cluster would take, from the measured task times and overhead. Every
figure is wall-clock on a shared machine: each line quotes the load average. The loop runs in a
spawned process with NUMBA_NUM_THREADS=1, as a worker does; every measurement starts warm (kernels
loaded), and the same subjects (an LHS sample of config/population.yaml, seed 0) go through each.
"""

from __future__ import annotations

import dataclasses
import heapq
import os
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

from finger_tap.model import default_plant
from finger_tap.optim import SolveSettings, default_task
from finger_tap.population.plan import subjects as design_subjects
from finger_tap.population.runner import dask_client, run_subjects
from finger_tap.population.sampling import design
from finger_tap.population.search import SearchSettings
from finger_tap.population.space import load_space
from finger_tap.population.subject import Problem, Subject, evaluate

#: Quick-mode subjects per throughput measurement, and full-mode subjects timed on one core.
QUICK_SUBJECTS = 8
FULL_SUBJECTS = 3
MORRIS_OUT = Path("results/population-bench")
#: Where :func:`throughput` leaves the measured per-task overhead for the cluster estimate.
MEASURED = Path("results/population-throughput.json")


def _load() -> str:
    return f"{os.getloadavg()[0]:.1f}"


def _problem(quick: bool) -> Problem:
    plant = default_plant()
    return Problem(plant, default_task(), load_space(None, plant),
                   dataclasses.replace(SolveSettings.quick() if quick else SolveSettings(), seed=0),
                   SearchSettings.quick() if quick else SearchSettings())


def _subjects(problem: Problem, n: int) -> list[Subject]:
    return design_subjects(problem, design(problem.space, "lhs", n, seed=0))[1:]  # the sample, not the paper's


def _loop(problem: Problem, subjects: list[Subject]) -> list[tuple[float, float]]:
    """Each subject's (wall, CPU) seconds, evaluated one after another in this (spawned, single-core) process."""
    from finger_tap.population.worker import warm_up

    warm_up()
    seconds = []
    for subject in subjects:
        record = evaluate(subject, problem)
        seconds.append((record.wall_seconds, record.cpu_seconds))
    return seconds


def loop_seconds(problem: Problem, subjects: list[Subject]) -> list[tuple[float, float]]:
    """:func:`_loop` in a fresh process with one numba thread (the environment is read at its numba import)."""
    previous = os.environ.get("NUMBA_NUM_THREADS")
    os.environ["NUMBA_NUM_THREADS"] = "1"
    try:
        with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
            return pool.submit(_loop, problem, subjects).result()
    finally:
        if previous is None:
            del os.environ["NUMBA_NUM_THREADS"]
        else:
            os.environ["NUMBA_NUM_THREADS"] = previous


def dask_seconds(problem: Problem, subjects: list[Subject], workers: int) -> tuple[float, float]:
    """Wall time from submitting ``subjects`` to the last result on a warm LocalCluster of ``workers``, and the CPU
    time spent: the tasks' own (on the workers) plus this process's (client, scheduler and nannies)."""
    records = []
    with tempfile.TemporaryDirectory() as out, dask_client(workers) as client:
        tic, cpu = time.perf_counter(), time.process_time()
        run_subjects(client, problem, subjects, Path(out), f"bench{workers}", records.append)
        return time.perf_counter() - tic, time.process_time() - cpu + sum(r.cpu_seconds for r in records)


def makespan(durations: list[float], workers: int, overhead: float, warm_up: float) -> float:
    """Wall time of tasks of these durations handed in order to whichever of ``workers`` is free first (s)."""
    free = [warm_up] * workers
    for d in durations:
        heapq.heappush(free, heapq.heappop(free) + d + overhead)
    return max(free)


def throughput() -> None:
    import json

    quick = _problem(quick=True)
    subjects = _subjects(quick, QUICK_SUBJECTS)
    load = _load()
    timed = loop_seconds(quick, subjects)
    loop = [wall for wall, _ in timed]
    print(f"quick: median {statistics.median(loop):.1f} s per subject on one core (min {min(loop):.1f}, max "
          f"{max(loop):.1f}; CPU {statistics.median(c for _, c in timed):.1f} s; {len(loop)} subjects, in-process "
          f"loop); load {load} -> {_load()}", flush=True)
    load = _load()
    one, one_cpu = dask_seconds(quick, subjects, 1)
    loop_cpu = sum(c for _, c in timed)
    print(f"Dask, 1 worker: {one:.1f} s for {len(subjects)} subjects vs the loop's {sum(loop):.1f} s: overhead "
          f"{100 * (one / sum(loop) - 1):+.1f} % [target <= 5 %]; CPU {one_cpu:.1f} s vs the loop's {loop_cpu:.1f} s "
          f"({100 * (one_cpu / loop_cpu - 1):+.1f} %); load {load} -> {_load()}", flush=True)
    load = _load()
    two, _ = dask_seconds(quick, subjects, 2)
    print(f"Dask, 2 workers: {two:.1f} s: throughput {one / two:.2f}x that of 1 worker [target >= 1.7x]; "
          f"load {load} -> {_load()}", flush=True)
    full = _problem(quick=False)
    load = _load()
    seconds = loop_seconds(full, _subjects(full, FULL_SUBJECTS))
    print(f"full: median {statistics.median(w for w, _ in seconds):.1f} s per subject on one core, CPU "
          f"{statistics.median(c for _, c in seconds):.1f} s ({', '.join(f'{w:.1f}/{c:.1f}' for w, c in seconds)} "
          f"wall/CPU); load {load} -> {_load()}", flush=True)
    MEASURED.parent.mkdir(parents=True, exist_ok=True)
    MEASURED.write_text(json.dumps({"overhead_per_task_s": (one - sum(loop)) / len(subjects),
                                    "quick_loop_s": timed, "dask_1_s": one, "dask_2_s": two, "full_loop_s": seconds}))


def morris90(out: Path = MORRIS_OUT) -> None:
    """The full-mode Morris run (resumed if ``out`` holds part of it), then the cluster estimate from its table."""
    import json

    import pyarrow.parquet as pq

    command = [sys.executable, "-m", "finger_tap.cli", "population", "--method", "morris", "--samples", "10",
               "--out", str(out)] + (["--resume"] if (out / "run.json").exists() else [])
    subprocess.run(command, check=True)
    summary = json.loads((out / "summary.json").read_text())
    for s in summary["sessions"]:
        print(f"Morris 8 x 10 (91 subjects), full mode: a session of {s['workers']} workers ran {s['subjects']} "
              f"subjects in {s['seconds'] / 60:.1f} min [target <= 45 min for all 91]; load {s['load'][0]:.1f} -> "
              f"{s['load'][1]:.1f}", flush=True)
    table = pq.read_table(out / "subjects.parquet")
    # a dedicated core takes the task's CPU time; this machine's wall times also hold its other users' share
    basis = "cpu_seconds" if "cpu_seconds" in table.column_names else "wall_seconds"
    durations = table.column(basis).to_pylist()
    print(f"task durations: {basis} of the {len(durations)} tasks, median {statistics.median(durations):.1f} s")
    warm = max((w["warm_up_seconds"] for s in summary["sessions"] for w in s["worker_states"]), default=0.0)
    # per task: Dask at one worker against the plain loop (throughput(), make bench); none if not measured
    overhead = max(0.0, json.loads(MEASURED.read_text())["overhead_per_task_s"]) if MEASURED.exists() else 0.0
    print(f"per-task Dask overhead {overhead:.2f} s ({MEASURED if MEASURED.exists() else 'not measured'})")
    for label, tasks in (("this Morris run (91 tasks)", durations),
                         ("a Sobol run, N = 256 (2561 tasks, these durations repeated)",
                          [durations[i % len(durations)] for i in range(256 * 10 + 1)])):
        span = makespan(tasks, 64, overhead, warm)
        print(f"64 single-core workers, {label}: about {span / 60:.1f} min (longest task {max(tasks):.0f} s, "
              f"total {sum(tasks) / 3600:.2f} core-hours, warm-up {warm:.0f} s)", flush=True)


def main() -> None:
    throughput()


if __name__ == "__main__":
    if "--morris90" in sys.argv:  # [--morris90 [DIR]]: run (or resume) it in DIR, then the estimate
        rest = sys.argv[sys.argv.index("--morris90") + 1:]
        morris90(Path(rest[0]) if rest else MORRIS_OUT)
    else:
        main()
