"""``finger-tap optimize``: optimal excitations for one tapping frequency, written as a coefficient file.

With ``--free``, the excitations are free functions of time (direct collocation,
:mod:`finger_tap.optim.free_control`) and the file is an excitation table
(:mod:`finger_tap.model.table_excitation`). ``--periodic`` solves for one steady cycle: with the Fourier
series, the 30 coefficients and the cycle's start state (:mod:`finger_tap.optim.periodic`), written into
the coefficient file as its ``start``.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import sys
from collections.abc import Callable
from pathlib import Path

from finger_tap.commands.common import add_params_argument, positive, problem_from, writable_file
from finger_tap.errors import InputError
from finger_tap.model import Plant, save_coefficients
from finger_tap.optim.task import Task

HELP = "find the optimal excitations for one tapping frequency"
DESCRIPTION = ("Minimize J = mu J1 + (1 - mu) J2 over the 30 Fourier coefficients (CMA-ES, then SQP from several "
               "starts) and write the coefficient file (paper form) with the solve's metrics. With --free, over "
               "excitations free in time (Hermite-Simpson collocation, IPOPT) and write an excitation table with the "
               "solve's metrics.")


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("--frequency", type=float, required=True, metavar="HZ", help="tapping frequency f_d, Hz")
    add_params_argument(p)
    p.add_argument("--amplitude", type=float, metavar="RAD", help="tapping amplitude A, rad (default: task.amplitude)")
    p.add_argument("--mass-scale", type=float, default=1.0, metavar="S",
                   help="finger mass and inertia multiplied by S (default 1)")
    p.add_argument("--seed", type=int, metavar="N", help="seed of the global search (default 0; not with --free)")
    p.add_argument("--quick", action="store_true",
                   help="small search budget, or coarse meshes with --free (smoke runs, CI)")
    p.add_argument("--free", action="store_true",
                   help="excitations free in time (direct collocation); writes an excitation table")
    p.add_argument("--periodic", action="store_true",
                   help="one steady cycle: all six states equal at 0 and one period, the start free (with the "
                   "Fourier series it is written into the coefficient file as 'start')")
    p.add_argument("--out", required=True, metavar="C.yaml",
                   help="coefficient file (or, with --free, excitation table) to write")


def run(args: argparse.Namespace) -> int:
    if args.free and args.seed is not None:
        raise InputError("--seed applies to the Fourier solve's global search, not to --free")
    plant, task = problem_from(args)
    out = writable_file("--out", args.out)
    changes = {"frequency": args.frequency}
    if args.amplitude is not None:
        changes["amplitude"] = args.amplitude
    task = task.replace(**changes)
    scale = positive("--mass-scale", args.mass_scale)
    if scale != 1.0:
        plant = plant.with_mass_scale(scale)
    seed = 0 if args.seed is None else args.seed
    if seed < 0:
        raise InputError(f"--seed must be a non-negative integer, got {seed}")
    if args.free:
        return _free(plant, task, args.periodic, args.quick, out)
    from finger_tap.optim import SolveSettings, optimize

    settings = dataclasses.replace(SolveSettings.quick() if args.quick else SolveSettings(), seed=seed)
    if args.periodic:
        from finger_tap.optim.periodic import PeriodicSettings, optimize_periodic

        budget = PeriodicSettings.quick() if args.quick else PeriodicSettings()
        periodic = optimize_periodic(plant, task, settings=dataclasses.replace(budget, solve=settings),
                                     progress=_progress)
        return _write(out, "coefficients", functools.partial(save_coefficients, start=periodic.start),
                      periodic.excitation, periodic.metrics())
    solution = optimize(plant, task, settings=settings, progress=_progress)
    return _write(out, "coefficients", save_coefficients, solution.excitation, solution.metrics())


def _free(plant: Plant, task: Task, periodic: bool, quick: bool, out: Path) -> int:
    """The free-control solve (collocation), written as an excitation table."""
    from finger_tap.model.table_excitation import save_table
    from finger_tap.optim.free_control import MeshSettings, optimize_free

    solution = optimize_free(plant, task, periodic=periodic,
                             settings=MeshSettings.quick() if quick else MeshSettings(), progress=_progress)
    return _write(out, "excitation table", save_table, solution.excitation, solution.metrics())


def _write(out: Path, what: str, save: Callable, excitation: object, metrics: dict) -> int:
    """Write the solution with ``save``, print its metrics and where it went."""
    out.parent.mkdir(parents=True, exist_ok=True)
    replaced = out.exists()
    save(out, excitation, metrics)
    _print_metrics(metrics)
    print(f"{what} -> {out}" + (" (replaced the existing file)" if replaced else ""))
    return 0


def _progress(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _print_metrics(metrics: dict) -> None:
    for key, value in metrics.items():
        print(f"{key}: {value:.6g}" if isinstance(value, float) else f"{key}: {value}")
