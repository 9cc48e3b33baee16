"""``finger-tap optimize``: optimal excitations for one tapping frequency, written as a coefficient file."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from finger_tap.commands.common import add_params_argument, parameters_from, positive
from finger_tap.errors import InputError
from finger_tap.model import save_coefficients


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "optimize",
        help="find the optimal excitations for one tapping frequency",
        description="Minimize J = mu J1 + (1 - mu) J2 over the 30 Fourier coefficients (CMA-ES, then SQP from "
                    "several starts) and write the coefficient file (paper form) with the solve's metrics.",
    )
    p.add_argument("--frequency", type=float, required=True, metavar="HZ", help="tapping frequency f_d, Hz")
    add_params_argument(p)
    p.add_argument("--amplitude", type=float, metavar="RAD", help="tapping amplitude A, rad (default: task.amplitude)")
    p.add_argument("--mass-scale", type=float, default=1.0, metavar="S",
                   help="finger mass and inertia multiplied by S (default 1)")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="seed of the global search (default 0)")
    p.add_argument("--quick", action="store_true", help="small search budget (smoke runs, CI)")
    p.add_argument("--out", required=True, metavar="C.yaml", help="coefficient file to write")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from finger_tap.optim import SolveSettings, optimize

    params = parameters_from(args)
    overrides = {"task.frequency": args.frequency}
    if args.amplitude is not None:
        overrides["task.amplitude"] = args.amplitude
    params = params.replace(**overrides)
    scale = positive("--mass-scale", args.mass_scale)
    if scale != 1.0:
        params = params.with_mass_scale(scale)
    if args.seed < 0:
        raise InputError(f"--seed must be a non-negative integer, got {args.seed}")
    settings = dataclasses.replace(SolveSettings.quick() if args.quick else SolveSettings(), seed=args.seed)
    solution = optimize(params, settings=settings, progress=lambda line: print(line, file=sys.stderr, flush=True))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    metrics = solution.metrics()
    save_coefficients(out, solution.excitation, metrics)
    for key, value in metrics.items():
        print(f"{key}: {value:.6g}" if isinstance(value, float) else f"{key}: {value}")
    print(f"coefficients -> {out}")
    return 0
