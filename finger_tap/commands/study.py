"""``finger-tap study``: the paper's full study, resumable, with figures and REPORT.md."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from finger_tap.commands.common import (
    add_cluster_arguments,
    add_params_argument,
    cluster_from,
    problem_from,
    writable_file,
    writable_folder,
)

HELP = "run the paper's study (sweeps, sensitivities, frequency response) and write a report"
DESCRIPTION = ("Optimize every case of the study (frequency sweep, 50 % mass, small amplitude, specific tension), "
               "writing study.json after each (Ctrl-C keeps what is done; a rerun resumes); the comparison of "
               "the Fourier series with free excitations (collocation); the steady-state part (periodic optima "
               "from 2 Hz up, continued until the cycle saturates or loses stability); then the activation "
               "frequency response, figures and REPORT.md. Every solve is a Dask task, run as soon as the solves "
               "it continues from are done (a LocalCluster of one single-threaded worker per core, or --scheduler); "
               "the results do not depend on how many workers there are. "
               "A study.json of another plan is never overwritten unless --overwrite, which keeps it as a .bak.")


def configure(p: argparse.ArgumentParser) -> None:
    add_params_argument(p)
    p.add_argument("--out", default="results", metavar="DIR", help="output directory (default: results/)")
    p.add_argument("--quick", action="store_true", help="few cases, small budgets (CI: whole pipeline in minutes)")
    p.add_argument("--max-frequency", type=float, default=7.5, metavar="HZ",
                   help="last frequency of the sweep, Hz (default 7.5; 10 extends it)")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="seed of the global search (default 0)")
    add_cluster_arguments(p)
    p.add_argument("--rrd", metavar="FILE.rrd", help="also write every case's Rerun views (one recording per case)")
    p.add_argument("--report-only", action="store_true",
                   help="solve nothing: redo the frequency response, figures and REPORT.md from DIR/study.json")
    p.add_argument("--overwrite", action="store_true",
                   help="start afresh when DIR/study.json holds another plan or cannot be read (it is kept as a .bak)")


def run(args: argparse.Namespace) -> int:
    from finger_tap.errors import InputError
    from finger_tap.population.forkserver import start_worker_imports

    if args.seed < 0:
        raise InputError(f"--seed must be a non-negative integer, got {args.seed}")
    cluster = cluster_from(args)
    plant, task = problem_from(args)
    out = writable_folder("--out", args.out)
    rrd = writable_file("--rrd", args.rrd) if args.rrd else None
    if not args.report_only and cluster[1] is None:
        start_worker_imports()  # the local workers' imports, beside this process's own that follow

    from finger_tap.optim.records import StudyResults
    from finger_tap.optim.schedule import REPORT_WORK, run_parts
    from finger_tap.optim.study import StudyPlan
    from finger_tap.optim.study_outputs import finish, frequency_response
    from finger_tap.optim.study_run import study_parts
    from finger_tap.population.runner import dask_client

    plan = StudyPlan.make(task, quick=args.quick, max_frequency=args.max_frequency, seed=args.seed)
    if args.report_only:
        finish(plant, task, StudyResults.read(out / "study.json"), out, print)
        return 0
    out.mkdir(parents=True, exist_ok=True)

    def say(line: str) -> None:
        print(line, flush=True)

    path = out / "study.json"
    results, parts = study_parts(plant, task, plan, path, say, overwrite=args.overwrite)  # before any worker starts
    try:
        with dask_client(*cluster) as client:
            responses = client.submit(frequency_response, plant, plan.quick, priority=REPORT_WORK, pure=False)
            run_parts(client, parts, results, path, say)
            finish(plant, task, results, out, say, client, responses.result())
    except KeyboardInterrupt:
        print(f"interrupted: finished cases are in {path}; rerun to resume", file=sys.stderr)
        raise
    if rrd is not None:
        say(f"Rerun views -> {write_views(plant, task, results, rrd)}")
    return 0


def write_views(plant, task, results, path: Path) -> Path:
    """Every solved case's re-simulated optimum in one .rrd, one recording per case (keyed by its label)."""
    from finger_tap.io.rerun_views import save_rrds
    from finger_tap.io.runs import run_from_trajectory
    from finger_tap.optim.figures import case_trajectory
    from finger_tap.optim.records import GROUPS
    from finger_tap.optim.study import Case

    runs = {}
    for group in GROUPS:
        for record in results.cases[group]:
            trajectory, case_task = case_trajectory(plant, task, record)
            runs[Case.of(group, record).label()] = run_from_trajectory(trajectory, case_task)
    return save_rrds(runs, path)
