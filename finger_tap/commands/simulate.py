"""``finger-tap simulate``: one forward simulation of a coefficient file or an excitation table, written as CSV."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from finger_tap.commands.common import add_params_argument, finite, parameters_from, positive
from finger_tap.errors import InputError
from finger_tap.model import simulate
from finger_tap.model.table_excitation import TIME_TOLERANCE, TableExcitation, load_excitation


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate the finger driven by a coefficient file or an excitation table",
        description="Forward-simulate the finger driven by Fourier excitations (a coefficient file) or by an "
                    "excitation table (finger-tap optimize --free; told apart by content) and write the trajectory "
                    "as CSV (SI units). The task frequency (and amplitude, if given) come from the file.",
    )
    p.add_argument("--coefficients", required=True, metavar="C.yaml",
                   help="coefficient file (paper form) or excitation table")
    add_params_argument(p)
    p.add_argument("--t-end", type=float, metavar="S", help="simulated time, s (default: task.cycles / frequency)")
    p.add_argument("--theta0", type=float, metavar="RAD", help="initial MCP angle, rad (default: theta_d(0) = 0)")
    p.add_argument("--omega0", type=float, metavar="RAD_PER_S",
                   help="initial angular velocity, rad/s (default: theta_d'(0) = 2 pi f A)")
    p.add_argument("--dt-out", type=float, metavar="S", help="output spacing, s (default: every integrator step)")
    p.add_argument("--out", required=True, metavar="traj.csv", help="trajectory CSV to write")
    p.add_argument("--rrd", metavar="FILE.rrd", help="also write the run's Rerun views (as finger-tap replay)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    params = parameters_from(args)
    excitation = load_excitation(args.coefficients, params.task.fourier_order)
    overrides = {"task.frequency": excitation.frequency}
    if excitation.amplitude is not None:
        overrides["task.amplitude"] = excitation.amplitude
    params = params.replace(**overrides)
    t_end = positive("--t-end", args.t_end)
    dt_out = positive("--dt-out", args.dt_out)
    if dt_out is not None and dt_out > (t_end or params.task.duration):
        raise InputError(f"--dt-out must not exceed the simulated time {t_end or params.task.duration:g} s")
    if isinstance(excitation, TableExcitation) and not excitation.periodic \
            and (t_end or params.task.duration) > excitation.span * (1.0 + TIME_TOLERANCE):
        raise InputError(f"--t-end must not exceed the excitation table's {excitation.span:g} s "
                         f"(got {t_end or params.task.duration:g} s; the default is task.cycles / frequency)")
    start = time.perf_counter()
    trajectory = simulate(params, excitation, t_end, finite("--theta0", args.theta0),
                          finite("--omega0", args.omega0), dt_out)
    wall = time.perf_counter() - start
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    trajectory.write_csv(out)
    print(f"J1 = {trajectory.effort:.6g}  (effort)")
    print(f"J2 = {trajectory.tracking:.6g}  (tracking)")
    print(f"J  = {trajectory.cost:.6g}  (mu = {params.task.effort_weight:g})")
    print(f"wall time: {wall * 1e3:.2f} ms for {trajectory.t[-1]:.4g} s simulated; "
          f"{trajectory.t.size} samples -> {out}")
    if args.rrd:
        from finger_tap.io.rerun_views import save_rrd
        from finger_tap.io.runs import run_from_trajectory

        print(f"Rerun views -> {save_rrd(run_from_trajectory(trajectory, params), args.rrd)}")
    return 0
