"""``finger-tap population``: the maximum tapping frequency over sampled subjects, and which properties set it."""

from __future__ import annotations

import argparse
import os
import sys
import time

from finger_tap.commands.common import (
    add_cluster_arguments,
    add_params_argument,
    cluster_from,
    problem_from,
    writable_folder,
)

HELP = "sample subjects, find each one's maximum tapping frequency on Dask, and the global sensitivity"
DESCRIPTION = (
    "Sample subjects from a parameter space file with SALib (Morris screening by default), locate each one's "
    "maximum tapping frequency (the highest frequency before the first muscle saturates) by bracketing and "
    "bisection with continuation, one Dask task per subject (a LocalCluster of one single-threaded worker per "
    "core, or --scheduler), writing every finished subject at once (Ctrl-C keeps them; --resume skips them), "
    "then subjects.parquet, summary.json (sensitivity indices, Spearman correlations, the distribution), figures "
    "and POPULATION.md. --samples is SALib's N: Morris trajectories (D + 1 subjects each), the Sobol base sample "
    "(a power of 2; N (D + 2) subjects), or the number of LHS subjects.")


def configure(p: argparse.ArgumentParser) -> None:
    add_params_argument(p)
    p.add_argument("--samples", type=int, default=None, metavar="N",
                   help="SALib's N (default: 10 Morris trajectories, Sobol 64, LHS 100)")
    p.add_argument("--method", choices=("morris", "sobol", "lhs"), default="morris",
                   help="morris (screening, default), sobol (S1 and ST, for clusters) or lhs (distribution)")
    p.add_argument("--space", default=None, metavar="SPACE.yaml",
                   help="parameter space file (default: the installed config/population.yaml)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the sample and of the solver (default 0)")
    add_cluster_arguments(p)
    p.add_argument("--quick", action="store_true",
                   help="small solve budgets and a 0.25 Hz bisection tolerance (CI and smoke runs)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out, skipping finished subjects")
    p.add_argument("--out", default="results/population", metavar="DIR",
                   help="output directory (default: results/population/)")


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from finger_tap.optim import SolveSettings
    from finger_tap.optim.schedule import duration
    from finger_tap.population import outputs
    from finger_tap.population.plan import open_run, plan_document, subjects
    from finger_tap.population.progress import Progress
    from finger_tap.population.runner import dask_client, run_subjects
    from finger_tap.population.sampling import DEFAULT_SAMPLES, design
    from finger_tap.population.search import SearchSettings
    from finger_tap.population.space import load_space
    from finger_tap.population.subject import Problem
    from finger_tap.population.worker import state as worker_state

    out = writable_folder("--out", args.out)
    cluster = cluster_from(args)
    plant, task = problem_from(args)
    space = load_space(args.space, plant)
    sample = design(space, args.method, args.samples or DEFAULT_SAMPLES[args.method], args.seed)
    solve = dataclasses.replace(SolveSettings.quick() if args.quick else SolveSettings(), seed=args.seed)
    problem = Problem(plant, task, space, solve, SearchSettings.quick() if args.quick else SearchSettings())
    plan = plan_document(problem, sample, args.quick)
    done = open_run(out, plan, args.resume)
    everyone = subjects(problem, sample)
    todo = [s for s in everyone if s.index not in done]
    print(f"{args.method}: {sample.subjects} subjects over {len(space.parameters)} parameters, plus the paper's"
          + (f"; resuming {out}: {len(everyone) - len(todo)} of {len(everyone)} already done" if done else ""),
          flush=True)
    if todo:
        progress = Progress(len(everyone), len(everyone) - len(todo))

        def report(record) -> None:
            found = (f"f_max {record.f_max:.2f} Hz" if record.f_max is not None else f"censored {record.censored}") \
                if record.error is None else f"refused: {record.error}"
            progress.advance(f"subject {record.subject}: {found} ({record.solves} solves, {record.wall_seconds:.0f} s)")

        tic, load = time.perf_counter(), os.getloadavg()[0]
        try:
            with dask_client(*cluster) as client:
                workers = len(client.scheduler_info()["workers"])
                run_subjects(client, problem, todo, out, sample.digest()[:12], report)
                states = sorted(client.run(worker_state).values(), key=lambda w: w["pid"])
        except KeyboardInterrupt:
            print(f"\ninterrupted: {progress.done} of {len(everyone)} subjects are in {out}; rerun with --resume "
                  "to finish", file=sys.stderr)
            raise
        seconds = time.perf_counter() - tic
        outputs.add_session(out, {"subjects": len(todo), "seconds": seconds, "workers": workers,
                                  "load": [load, os.getloadavg()[0]], "worker_states": states})
        print(f"{len(todo)} subjects in {duration(seconds)}", flush=True)
    summary = outputs.finish(out, space, sample, plan)
    d = summary["distribution"]
    if d.get("n"):
        print(f"f_max: median {d['median']:.2f} Hz, 5-95 % {d['p5']:.2f}-{d['p95']:.2f} Hz; most influential: "
              f"{', '.join(summary['ranking'][:3])}")
    print(f"report -> {out / outputs.REPORT}", flush=True)
    return 0
