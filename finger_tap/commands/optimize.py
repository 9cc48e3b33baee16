"""``finger-tap optimize``: optimal excitations for one tapping frequency, written as a coefficient file."""

from __future__ import annotations

import argparse
import dataclasses
import sys

from finger_tap.commands.common import add_params_argument, positive, problem_from, writable_file
from finger_tap.errors import InputError
from finger_tap.model import save_coefficients

HELP = "find the optimal excitations for one tapping frequency"
DESCRIPTION = ("Minimize J = mu J1 + (1 - mu) J2 over the 30 Fourier coefficients (CMA-ES, then SQP from several "
               "starts) and write the coefficient file (paper form) with the solve's metrics.")


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("--frequency", type=float, required=True, metavar="HZ", help="tapping frequency f_d, Hz")
    add_params_argument(p)
    p.add_argument("--amplitude", type=float, metavar="RAD", help="tapping amplitude A, rad (default: task.amplitude)")
    p.add_argument("--mass-scale", type=float, default=1.0, metavar="S",
                   help="finger mass and inertia multiplied by S (default 1)")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="seed of the global search (default 0)")
    p.add_argument("--quick", action="store_true", help="small search budget (smoke runs, CI)")
    p.add_argument("--out", required=True, metavar="C.yaml", help="coefficient file to write")


def run(args: argparse.Namespace) -> int:
    from finger_tap.optim import SolveSettings, optimize

    plant, task = problem_from(args)
    out = writable_file("--out", args.out)
    changes = {"frequency": args.frequency}
    if args.amplitude is not None:
        changes["amplitude"] = args.amplitude
    task = task.replace(**changes)
    scale = positive("--mass-scale", args.mass_scale)
    if scale != 1.0:
        plant = plant.with_mass_scale(scale)
    if args.seed < 0:
        raise InputError(f"--seed must be a non-negative integer, got {args.seed}")
    settings = dataclasses.replace(SolveSettings.quick() if args.quick else SolveSettings(), seed=args.seed)
    solution = optimize(plant, task, settings=settings,
                        progress=lambda line: print(line, file=sys.stderr, flush=True))
    out.parent.mkdir(parents=True, exist_ok=True)
    replaced = out.exists()
    metrics = solution.metrics()
    save_coefficients(out, solution.excitation, metrics)
    for key, value in metrics.items():
        print(f"{key}: {value:.6g}" if isinstance(value, float) else f"{key}: {value}")
    print(f"coefficients -> {out}" + (" (replaced the existing file)" if replaced else ""))
    return 0
