"""``finger-tap simulate``: one forward simulation of a coefficient file or an excitation table, written as CSV.

A long run is simulated and written in segments (:func:`finger_tap.model.simulation.simulate_segments`),
so its memory does not grow with its duration; a CSV that would not fit on the disk is refused up
front with the estimate.
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
import time

import numpy as np

from finger_tap.commands.common import add_params_argument, finite, positive, problem_from, writable_file
from finger_tap.errors import InputError
from finger_tap.model import static_start
from finger_tap.model.simulation import SEGMENT_STEPS, TimeGrid, join, simulate_segments
from finger_tap.model.state import OMEGA, STATE_RANGES, THETA
from finger_tap.model.table_excitation import TIME_TOLERANCE, TableExcitation, read_excitation_file
from finger_tap.optim.tracking import rms_per_window

HELP = "simulate the finger driven by a coefficient file or an excitation table"
DESCRIPTION = ("Forward-simulate the finger driven by Fourier excitations (a coefficient file) or by an excitation "
               "table (finger-tap optimize --free; told apart by content) and write the trajectory as CSV (SI units). "
               "The task frequency (and amplitude, if given) come from the file.")
#: Bytes per CSV row, about (14 numbers of 10 significant digits).
ROW_BYTES = 240
#: Samples a Rerun file of one run may hold (about 100 MB of views); more needs a coarser --dt-out.
MAX_RRD_SAMPLES = 1_000_000
#: Runs of at least this many segments report progress and time left on stderr.
PROGRESS_SEGMENTS = 10


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("--coefficients", required=True, metavar="C.yaml",
                   help="coefficient file (paper form) or excitation table")
    add_params_argument(p)
    p.add_argument("--t-end", type=float, metavar="S", help="simulated time, s (default: task.cycles / frequency)")
    p.add_argument("--theta0", type=float, metavar="RAD",
                   help="initial MCP angle, rad, in [-pi/2, pi/2] (default: the file's start state if it has one, "
                   "else theta_d(0) = 0)")
    p.add_argument("--omega0", type=float, metavar="RAD_PER_S",
                   help="initial angular velocity, rad/s, in [-100, 100] (default: the file's start state if it has "
                   "one, else theta_d'(0) = 2 pi f A); either flag starts from a static start instead of the file's")
    p.add_argument("--dt-out", type=float, metavar="S", help="output spacing, s (default: every integrator step)")
    p.add_argument("--out", required=True, metavar="traj.csv", help="trajectory CSV to write")
    p.add_argument("--rrd", metavar="FILE.rrd", help="also write the run's Rerun views (as finger-tap replay)")
    p.add_argument("--window", type=float, metavar="S",
                   help="also print the tracking RMS error (deg) of theta - theta_d in every window of S s")


def _in_range(flag: str, value: float | None, bounds: tuple[float, float], unit: str) -> float | None:
    if value is not None and not bounds[0] <= finite(flag, value) <= bounds[1]:
        raise InputError(f"{flag} must be in [{bounds[0]:.4g}, {bounds[1]:.4g}] {unit}, got {value!r}")
    return value


def run(args: argparse.Namespace) -> int:
    plant, task = problem_from(args)
    excitation, file_start = read_excitation_file(args.coefficients, task.fourier_order)
    task = task.matching(excitation)
    out = writable_file("--out", args.out)
    rrd = writable_file("--rrd", args.rrd) if args.rrd else None
    t_end = positive("--t-end", args.t_end) or task.duration
    dt_out = positive("--dt-out", args.dt_out)
    window = positive("--window", args.window)
    if window is not None and window > t_end:
        raise InputError(f"--window must not exceed the simulated time {t_end:g} s, got {window:g} s")
    if dt_out is not None and dt_out > t_end:
        raise InputError(f"--dt-out must not exceed the simulated time {t_end:g} s")
    if isinstance(excitation, TableExcitation) and not excitation.periodic \
            and t_end > excitation.span * (1.0 + TIME_TOLERANCE):
        raise InputError(f"--t-end must not exceed the excitation table's {excitation.span:g} s "
                         f"(got {t_end:g} s; the default is task.cycles / frequency)")
    theta0 = _in_range("--theta0", args.theta0, STATE_RANGES[THETA], "rad")
    omega0 = _in_range("--omega0", args.omega0, STATE_RANGES[OMEGA], "rad/s")
    grid = TimeGrid.make(t_end, plant.simulation.time_step, dt_out)
    samples = grid.n_steps // grid.stride + 1
    out.parent.mkdir(parents=True, exist_ok=True)
    free = shutil.disk_usage(out.parent).free
    if samples * ROW_BYTES > free:
        raise InputError(f"--out {out}: {samples} samples need about {samples * ROW_BYTES / 1e9:.3g} GB, "
                         f"{free / 1e9:.3g} GB free: use a larger --dt-out or a shorter --t-end")
    if rrd is not None and samples > MAX_RRD_SAMPLES:
        raise InputError(f"--rrd: {samples} samples are too many for a Rerun view (at most {MAX_RRD_SAMPLES}): "
                         "use a larger --dt-out")
    start = task.start_state(plant, excitation) if file_start is None else file_start
    if theta0 is not None or omega0 is not None:
        start = static_start(plant, start.theta if theta0 is None else theta0,
                             start.omega if omega0 is None else omega0, excitation.evaluate(0.0)[0])
    replaced = out.exists()
    tic = time.perf_counter()
    kept = []
    errors: list[tuple[np.ndarray, np.ndarray]] = []  # (t, theta - theta_d) of each segment, with --window
    segments = len(grid.segments(SEGMENT_STEPS))
    with open(out, "w") as csv:
        for k, segment in enumerate(simulate_segments(plant, excitation, start, t_end, dt_out, task.reference())):
            segment.write_csv(csv, header=k == 0)
            if rrd is not None:
                kept.append(segment)
            if window is not None:
                errors.append((segment.t, segment.theta - segment.theta_desired))
            if segments >= PROGRESS_SEGMENTS and (k + 1) % max(1, segments // 20) == 0:
                left = (time.perf_counter() - tic) * (segments - k - 1) / (k + 1)
                print(f"simulated {segment.t[-1]:.6g} of {t_end:g} s, about {left:.0f} s left", file=sys.stderr,
                      flush=True)
    wall = time.perf_counter() - tic
    print(f"J1 = {segment.effort:.6g}  (effort)")
    print(f"J2 = {segment.tracking:.6g}  (tracking)")
    print(f"J  = {task.cost(segment.effort, segment.tracking):.6g}  (mu = {task.effort_weight:g})")
    print("start: " + ("the file's start state (a steady cycle's)" if file_start is not None and theta0 is None
                       and omega0 is None else "static, on the task or the flags"))
    if window is not None:
        starts, rms = rms_per_window(np.concatenate([t for t, _ in errors]),
                                     np.concatenate([e for _, e in errors]), window)
        print(f"tracking RMS per {window:g} s window, deg: "
              + " ".join(f"{t0:g}:{math.degrees(r):.3f}" for t0, r in zip(starts, rms, strict=True)))
    print(f"wall time: {wall * 1e3:.2f} ms for {segment.t[-1]:.4g} s simulated; {samples} samples -> {out}"
          + (" (replaced the existing file)" if replaced else ""))
    if rrd is not None:
        from finger_tap.io.rerun_views import save_rrd
        from finger_tap.io.runs import run_from_trajectory

        print(f"Rerun views -> {save_rrd(run_from_trajectory(join(kept) if len(kept) > 1 else kept[0], task), rrd)}")
    return 0
