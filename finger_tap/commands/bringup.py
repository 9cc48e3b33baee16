"""``finger-tap bringup``: the three nodes as separate processes, stopped cleanly, with a summary.

The same set as ``launch/finger_tap.launch.py``: the simulator publishes ``/clock``, the
generator and the optimizer run on sim time. The run ends at ``--duration`` simulated
seconds after the motion starts, on Ctrl-C (SIGINT) or SIGTERM; every node then gets
SIGINT and the summary compares the live theta(t) with ``simulate`` of the same set from the
same start, and gives the tracking of joint_states against desired_joint_states by stamp, overall
and per 1 s window (``--require-rms DEG`` makes a window after :data:`SETTLE` s above it an exit status 1).
``--perturb T:TORQUE:DURATION`` pushes the finger: a torque pulse on ``external_torque``, stamped
T s after the motion's start and held for DURATION s.
"""

from __future__ import annotations

import argparse
import math
import signal
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from finger_tap.commands.common import (
    add_params_argument,
    positive,
    problem_from,
    writable_file,
    writable_folder,
)
from finger_tap.contract import MAX_EXTERNAL_TORQUE
from finger_tap.errors import InputError
from finger_tap.model import Plant, load_coefficients
from finger_tap.model.parameter_file import default_parameters_path
from finger_tap.model.simulation import load_stream_kernels
from finger_tap.optim.task import Task
from finger_tap.ros.processes import NodeProcess, ProcessGroup, ros_environment

if TYPE_CHECKING:
    from finger_tap.ros.observer import Observer

#: Live and offline theta must agree to this RMS, deg. Measured 0.012 deg (real time and lockstep at 100 Hz, 6 Hz
#: set, 2 s; 0.038 deg before the start-up fixes): the hold of mid-interval samples, which is deterministic. The limit
#: is 2.6 times the largest measured, and below the two timing faults it must catch by as much: commands sampled at
#: the start of their hold interval (0.29 deg) and commands 1 ms ahead of their stamps (0.50 deg).
AGREEMENT_LIMIT = 0.1
#: Wall seconds to wait at the end for the latched schedule, if the observer has not got it yet.
SCHEDULE_WAIT = 10.0
#: Largest real-time factor the simulator accepts.
MAX_REAL_TIME_FACTOR = 1000.0
#: Tracking is printed per window of this many simulated s.
WINDOW = 1.0
#: --require-rms judges the windows from this many simulated s after the motion's start on.
SETTLE = 3.0

HELP = "run the excitation generator, simulator and optimizer nodes, then summarize"
DESCRIPTION = ("Start the excitation_generator, simulator and optimizer nodes (one process each, sim time from the "
               "simulator's /clock), stop them after --duration simulated seconds of motion or on Ctrl-C/SIGTERM, "
               "and compare the live motion with the offline simulation.")


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("--frequency", type=float, metavar="HZ",
                   help="tapping frequency (default: the coefficient file's, else task.frequency)")
    p.add_argument("--duration", type=float, default=10.0, metavar="S",
                   help="simulated seconds of motion before stopping (default 10)")
    add_params_argument(p)
    p.add_argument("--coefficients", metavar="C.yaml",
                   help="start from this coefficient file (the optimizer then solves only on parameter changes); "
                        "default: the optimizer solves at start")
    p.add_argument("--real-time-factor", type=float, default=1.0, metavar="R",
                   help="simulated s per wall s; 0 = lockstep, as fast as the nodes go (default 1)")
    p.add_argument("--rate", type=float, default=1000.0, metavar="HZ",
                   help="muscle_excitation samples per simulated s (default 1000)")
    p.add_argument("--publish-rate", type=float, default=1000.0, metavar="HZ",
                   help="joint_states per simulated s (default 1000)")
    p.add_argument("--quick", action="store_true", help="small optimizer budget (smoke runs, tests)")
    p.add_argument("--run-dir", default="runs/bringup", metavar="DIR",
                   help="node logs and the optimizer's coefficient file (default runs/bringup)")
    p.add_argument("--timeout", type=float, default=900.0, metavar="S",
                   help="wall seconds to wait for the whole run, solving included (default 900)")
    # --- recording and live view (finger_tap/io, docs/RECORDING.md) ---
    p.add_argument("--record", metavar="BAG", help="also record every finger_tap topic (recorder node): a bag "
                   "directory, as ros2 bag record -s mcap writes it, or a bare FILE.mcap")
    p.add_argument("--rerun", action="store_true",
                   help="also stream live to a Rerun viewer at 127.0.0.1:9876 (start one: rerun --bind 127.0.0.1)")
    # --- disturbances and targets (docs/STEADY_STATE.md) ---
    p.add_argument("--perturb", action="append", default=[], metavar="T:TORQUE:DURATION",
                   help="a torque pulse on the joint: TORQUE N m (flexion positive, |TORQUE| <= "
                        f"{MAX_EXTERNAL_TORQUE:g}) from T s after the motion's start for DURATION s; repeatable")
    p.add_argument("--closed-loop", action="store_true",
                   help="the optimizer re-plans from the live state ahead of every period boundary (needs "
                        "--coefficients, ideally a periodic optimum, and a paced run)")
    p.add_argument("--replan-every", type=int, default=3, metavar="N",
                   help="with --closed-loop: re-plan for every N-th period boundary over N periods, starting 0.9 N "
                        "periods ahead (default 3)")
    p.add_argument("--require-rms", type=float, metavar="DEG",
                   help=f"exit with status 1 if the tracking RMS of any {WINDOW:g} s window from {SETTLE:g} s on "
                        "exceeds DEG")


def perturbations(values: list[str], duration: float) -> list[tuple[float, float, float]]:
    """(start s, torque N m, duration s) of each --perturb T:TORQUE:DURATION, checked."""
    pulses = []
    for value in values:
        parts = value.split(":")
        try:
            start, torque, width = (float(v) for v in parts)
        except ValueError:
            raise InputError(f"--perturb must be T:TORQUE:DURATION (three numbers: s, N m, s), got {value!r}") from None
        if not (math.isfinite(start) and 0.0 <= start < duration):
            raise InputError(f"--perturb {value}: T must be in [0, --duration = {duration:g}) s, got {start!r}")
        if not (math.isfinite(torque) and abs(torque) <= MAX_EXTERNAL_TORQUE):
            raise InputError(f"--perturb {value}: TORQUE must be in [-{MAX_EXTERNAL_TORQUE:g}, "
                             f"{MAX_EXTERNAL_TORQUE:g}] N m, got {torque!r}")
        if not (math.isfinite(width) and width > 0.0):
            raise InputError(f"--perturb {value}: DURATION must be a positive finite time in s, got {width!r}")
        pulses.append((start, torque, width))
    return pulses


def node_processes(*, params_file: str, frequency: float, coefficients: str | None = None,
                   real_time_factor: float = 1.0, rate: float = 1000.0, publish_rate: float = 1000.0,
                   quick: bool = False, run_dir: str = "runs/bringup", listeners: int = 0,
                   recorder: str = "", closed_loop: bool = False, replan_every: int = 3) -> list[NodeProcess]:
    """The nodes of a bring-up (and of the launch file), in start order; one entry per process.

    The simulator comes first: the bring-up waits for its joint_states before starting the rest.
    The motion starts once ``listeners`` joint_states subscribers are matched (the simulator's
    ``wait_for_listeners``). The simulator takes the task from the generator's schedule. With ``recorder`` (its node
    name) the simulator, the generator and the optimizer's ``tracking_cost`` wait for it
    (:mod:`finger_tap.nodes.recorder_link`).
    """
    link = {"wait_for_recorder": recorder} if recorder else {}
    return [
        NodeProcess("simulator", {"publish_clock": True, "real_time_factor": real_time_factor,
                                  "command_rate": rate, "publish_rate": publish_rate,
                                  "wait_for_listeners": listeners, **link}, params_file),
        NodeProcess("excitation_generator", {"use_sim_time": True, "rate": rate, "desired_rate": publish_rate,
                                             "coefficients_file": coefficients or "", **link}, params_file),
        NodeProcess("optimizer", {"use_sim_time": True, "frequency": frequency, "closed_loop": closed_loop,
                                  "replan_every": replan_every, "replan_lead": 0.9 * replan_every / frequency,
                                  "solve_on_start": coefficients is None, "quick": quick,
                                  "output_file": str(Path(run_dir) / "coefficients.yaml"), **link}, params_file),
    ]


def recorder_process(record: Path | None, rerun: bool) -> NodeProcess | None:
    """The recorder for ``--record``/``--rerun`` (log times on the simulator's /clock), else None."""
    if record is None and not rerun:
        return None
    return NodeProcess("recorder", {"output": str(record.resolve()) if record else "", "rerun": rerun,
                                    "use_sim_time": True})


class _Stop:
    """SIGINT/SIGTERM set a flag; the run loop then stops the nodes (they never see the terminal's signal)."""

    def __init__(self) -> None:
        self.signal: int | None = None
        self._previous = {s: signal.signal(s, self._handle) for s in (signal.SIGINT, signal.SIGTERM)}

    def _handle(self, signum: int, frame: object) -> None:
        self.signal = signum

    def restore(self) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)


def _checked_arguments(args: argparse.Namespace, task: Task) -> tuple[float, float]:
    """(duration s, frequency Hz) after checking every number and the coefficient file."""
    duration = positive("--duration", args.duration)
    positive("--rate", args.rate)
    positive("--publish-rate", args.publish_rate)
    positive("--timeout", args.timeout)
    ratio = args.rate / args.publish_rate
    if ratio < 1.0 or abs(ratio - round(ratio)) > 1e-9:
        raise InputError(f"--publish-rate must divide --rate ({args.rate:g} Hz) a whole number of times, "
                         f"got {args.publish_rate:g} Hz")
    if not (math.isfinite(args.real_time_factor) and 0 <= args.real_time_factor <= MAX_REAL_TIME_FACTOR):
        raise InputError(f"--real-time-factor must be in [0, {MAX_REAL_TIME_FACTOR:g}], got {args.real_time_factor!r}")
    frequency = positive("--frequency", args.frequency) or task.frequency
    if args.coefficients:
        excitation = load_coefficients(args.coefficients, task.fourier_order)
        if args.frequency is not None and not math.isclose(args.frequency, excitation.frequency):
            raise InputError(f"--frequency {args.frequency:g} Hz disagrees with {args.coefficients} "
                             f"({excitation.frequency:g} Hz)")
        frequency = excitation.frequency
    return duration, frequency


def run(args: argparse.Namespace) -> int:
    plant, task = problem_from(args)
    duration, frequency = _checked_arguments(args, task)
    pulses = perturbations(args.perturb, duration)
    if not 1 <= args.replan_every <= 100:
        raise InputError(f"--replan-every must be an integer in [1, 100], got {args.replan_every}")
    if args.closed_loop and not args.coefficients:
        raise InputError("--closed-loop needs --coefficients (the set it re-plans from; a periodic optimum: "
                         "finger-tap optimize --periodic)")
    if args.closed_loop and args.real_time_factor == 0:
        raise InputError("--closed-loop needs a paced run (--real-time-factor > 0): in lockstep every plan is late")
    positive("--require-rms", args.require_rms)
    writable_folder("--run-dir", args.run_dir)
    record = writable_file("--record", args.record) if args.record else None
    params_file = str(Path(args.params).resolve()) if args.params else str(default_parameters_path())
    recorder = recorder_process(record, args.rerun)
    # the motion starts once the observer, the optimizer and a recorder all listen: none misses its start
    nodes = node_processes(params_file=params_file, frequency=frequency, coefficients=args.coefficients,
                           real_time_factor=args.real_time_factor, rate=args.rate, publish_rate=args.publish_rate,
                           quick=args.quick, run_dir=args.run_dir, listeners=2 + (recorder is not None),
                           recorder="recorder" if recorder is not None and record is not None else "",
                           closed_loop=args.closed_loop, replan_every=args.replan_every)
    # compiled here once: on a cold cache the three nodes compiled at once on 2 cores and the generator starved
    load_stream_kernels(plant, 2, plant.simulation.time_step)
    stop = _Stop()
    # rclpy only here: the other subcommands (and the launch file) must not need it to start
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from finger_tap.ros.observer import Observer

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    observer = Observer(replans=args.closed_loop)
    group = ProcessGroup(args.run_dir, ros_environment())
    try:
        reason = _run_nodes(group, observer, stop, nodes, recorder, args, duration, frequency, pulses)
    finally:
        stop.restore()
    statuses = {n: p.returncode for n, p in group.processes.items()}
    print(f"stopped ({reason}); exit status: " + ", ".join(f"{n} {s}" for n, s in statuses.items()))
    missed = summary(observer, plant, task, args)
    observer.close()
    rclpy.try_shutdown()
    if recorder is not None:
        print("\n".join(line for line in group.log("recorder").splitlines() if line.startswith("recorder: ")))
    if args.closed_loop:  # plans that reached the generator after their boundary's first sample: dropped there
        dropped = [line.split("]: ", 1)[-1] for line in group.log("excitation_generator").splitlines()
                   if "sets made for a boundary and dropped" in line]
        print("re-plans at generator  " + (dropped[-1] if dropped else "none arrived late (none dropped)"))
    failed = [n for n, s in statuses.items() if s != 0]
    for name in failed:
        print(f"--- {name} log (last lines) ---\n" + "\n".join(group.log(name).splitlines()[-15:]))
    return 1 if failed or missed else 0


def _run_nodes(group: ProcessGroup, observer: Observer, stop: _Stop, nodes: list[NodeProcess],
               recorder: NodeProcess | None, args: argparse.Namespace, duration: float, frequency: float,
               pulses: list[tuple[float, float, float]]) -> str:
    """Start the nodes, wait for the motion (pushing the finger as ``pulses`` say), stop them all (the recorder
    last); why the run ended."""
    finished = False
    interrupted = lambda: stop.signal is not None or bool(group.exited())  # noqa: E731
    try:
        if recorder is not None:  # first: it subscribes to the contract topics before anything is published
            group.start_node(recorder)
            observer.spin_until(lambda: interrupted() or observer.count_subscribers("joint_states") >= 2,
                                args.timeout)
        group.start_node(nodes[0])
        observer.spin_until(lambda: interrupted() or observer.count_publishers("joint_states") > 0, args.timeout)
        for node in nodes[1:]:
            group.start_node(node)
        pace = "lockstep" if args.real_time_factor == 0 else f"real time x{args.real_time_factor:g}"
        print(f"finger-tap bringup: {', '.join(group.processes)} running (logs in {args.run_dir}/); "
              f"{frequency:g} Hz, {pace}, {duration:g} s of motion", flush=True)
        if pulses:  # stamped from the motion's start: sent once it has started and the simulator listens
            started = observer.spin_until(lambda: interrupted() or (observer.received > 0
                                          and observer.torque_listeners() > 0), args.timeout)
            if started and not interrupted():
                for line in observer.push(pulses):
                    print(line, flush=True)
        finished = observer.spin_until(lambda: interrupted() or observer.simulated >= duration, args.timeout)
    finally:
        early = group.exited()
        if observer.received and not observer.schedule and not early:
            # a short run (lockstep, or stopped at once) can end before discovery delivers the latched schedule
            # to the observer: it still comes while the generator runs
            observer.spin_until(lambda: bool(observer.schedule) or bool(group.exited()), SCHEDULE_WAIT)
        # the nodes first, the observer taking what they sent meanwhile; then the recorder, which takes it all
        nodes_only = [n for n in group.processes if recorder is None or n != recorder.executable]
        group.send(signal.SIGINT, nodes_only)
        observer.spin_until(lambda: set(group.exited()) >= set(nodes_only), 15.0)
        group.stop(signal.SIGINT)
    if stop.signal is not None:
        return "Ctrl-C" if stop.signal == signal.SIGINT else "SIGTERM"
    if early:
        return f"{', '.join(early)} exited early"
    return "end of --duration" if finished else "--timeout"


def summary(observer: Observer, plant: Plant, task: Task, args: argparse.Namespace) -> bool:
    """Print the tracking by stamp (overall, per window) and the live-versus-offline comparison for the set that
    started the motion; whether the tracking missed ``--require-rms``."""
    if observer.rejections.total:
        print(f"observer {observer.rejections.summary()}")
    if observer.stamps.size < 2 or not observer.schedule:
        print("no motion to compare (no schedule or no joint_states received)")
        return args.require_rms is not None
    tracking = observer.tracking()
    missed = args.require_rms is not None
    if tracking is not None:
        print(f"tracking by stamp      {tracking[1]:8.4f} deg RMS  (joint_states - desired_joint_states, "
              f"{tracking[0]} matched samples)")
        starts, rms = observer.tracking_windows(WINDOW)
        print(f"tracking per {WINDOW:g} s window, deg RMS (from the motion's start): "
              + " ".join(f"{t:g}:{r:.3f}" for t, r in zip(starts, rms, strict=True)))
        if args.require_rms is not None:
            judged = rms[starts >= SETTLE - 1e-9]
            missed = judged.size == 0 or bool(np.any(judged > args.require_rms))
            print(f"--require-rms {args.require_rms:g} deg from {SETTLE:g} s on: "
                  + ("MISSED" if missed else "met") + (f" (worst {judged.max():.3f} deg over {judged.size} windows)"
                                                         if judged.size else " (no window that late)"))
    _offline_lines(observer, plant, task, args)
    if observer.cost is not None:
        j1, j2, j = observer.cost
        print(f"tracking_cost (last)   J1 {j1:.4g}  J2 {j2:.4g}  J {j:.4g}")
    _replan_lines(observer)
    return missed


def _offline_lines(observer: Observer, plant: Plant, task: Task, args: argparse.Namespace) -> None:
    """The live motion against the offline simulation of the set that started it, over that set's stretch."""
    from finger_tap.ros.observer import compare_offline

    stamps, theta = observer.stamps, observer.theta
    playing = [p for _, p in observer.schedule if p.set_origin_ns <= stamps[0]]
    if not playing or not playing[-1].on_boundary(int(stamps[0])):
        print(f"the first joint_states received (t = {stamps[0] * 1e-9:.6f} s) is not a start of the set "
              "(the observer matched after the motion started): comparison skipped")
        return
    first = playing[-1]
    later = [p.set_origin_ns for _, p in observer.schedule if p.set_origin_ns > stamps[0]]
    end = int(stamps.searchsorted(min(later), "right")) if later else stamps.size
    if end < stamps.size:
        print(f"a new coefficient set started after {end} samples: comparing the first set's stretch only")
    start = first.start_state(task, plant)
    agreement = compare_offline(plant, task, first.excitation, start, stamps[:end], theta[:end],
                                round(1e9 / args.publish_rate))
    for line in agreement.lines(AGREEMENT_LIMIT):
        print(line)
    if args.perturb:
        print("(the offline simulation has no perturbation: live and offline part at the first pulse)")


def _replan_lines(observer: Observer) -> None:
    """The closed loop's re-plan statistics, if it re-planned."""
    stats = observer.replans
    if not stats:
        return
    wall = np.array([r["wall_time"] for r in stats]) * 1e3
    last = stats[-1]
    print(f"re-plans               {len(stats)} received, {last['published']:.0f} published, {last['dropped']:.0f} "
          f"dropped late, {last['kept']:.0f} kept the playing set; wall time p50 {np.percentile(wall, 50):.1f} ms, "
          f"p99 {np.percentile(wall, 99):.1f} ms, "
          f"max {wall.max():.1f} ms")
