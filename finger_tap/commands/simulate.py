"""``finger-tap simulate``: one forward simulation of a coefficient file or an excitation table, written as CSV."""

from __future__ import annotations

import argparse
import time

from finger_tap.commands.common import add_params_argument, finite, positive, problem_from, writable_file
from finger_tap.errors import InputError
from finger_tap.model import static_start
from finger_tap.model.table_excitation import TIME_TOLERANCE, TableExcitation, load_excitation

HELP = "simulate the finger driven by a coefficient file or an excitation table"
DESCRIPTION = ("Forward-simulate the finger driven by Fourier excitations (a coefficient file) or by an excitation "
               "table (finger-tap optimize --free; told apart by content) and write the trajectory as CSV (SI units). "
               "The task frequency (and amplitude, if given) come from the file.")


def configure(p: argparse.ArgumentParser) -> None:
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


def run(args: argparse.Namespace) -> int:
    plant, task = problem_from(args)
    excitation = load_excitation(args.coefficients, task.fourier_order)
    task = task.matching(excitation)
    out = writable_file("--out", args.out)
    rrd = writable_file("--rrd", args.rrd) if args.rrd else None
    t_end = positive("--t-end", args.t_end) or task.duration
    dt_out = positive("--dt-out", args.dt_out)
    if dt_out is not None and dt_out > t_end:
        raise InputError(f"--dt-out must not exceed the simulated time {t_end:g} s")
    if isinstance(excitation, TableExcitation) and not excitation.periodic \
            and t_end > excitation.span * (1.0 + TIME_TOLERANCE):
        raise InputError(f"--t-end must not exceed the excitation table's {excitation.span:g} s "
                         f"(got {t_end:g} s; the default is task.cycles / frequency)")
    start = task.start_state(plant, excitation)
    if args.theta0 is not None or args.omega0 is not None:
        theta = finite("--theta0", args.theta0)
        omega = finite("--omega0", args.omega0)
        start = static_start(plant, start.theta if theta is None else theta, start.omega if omega is None else omega,
                             excitation.evaluate(0.0)[0])
    tic = time.perf_counter()
    trajectory = task.simulate(plant, excitation, start, t_end, dt_out)
    wall = time.perf_counter() - tic
    out.parent.mkdir(parents=True, exist_ok=True)
    replaced = out.exists()
    trajectory.write_csv(out)
    print(f"J1 = {trajectory.effort:.6g}  (effort)")
    print(f"J2 = {trajectory.tracking:.6g}  (tracking)")
    print(f"J  = {task.cost(trajectory.effort, trajectory.tracking):.6g}  (mu = {task.effort_weight:g})")
    print(f"wall time: {wall * 1e3:.2f} ms for {trajectory.t[-1]:.4g} s simulated; "
          f"{trajectory.t.size} samples -> {out}" + (" (replaced the existing file)" if replaced else ""))
    if rrd is not None:
        from finger_tap.io.rerun_views import save_rrd
        from finger_tap.io.runs import run_from_trajectory

        print(f"Rerun views -> {save_rrd(run_from_trajectory(trajectory, task), rrd)}")
    return 0
