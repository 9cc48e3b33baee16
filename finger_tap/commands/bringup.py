"""``finger-tap bringup``: the three nodes as separate processes, stopped cleanly, with a summary.

The same set as ``launch/finger_tap.launch.py``: the simulator publishes ``/clock``, the
generator and the optimizer run on sim time. The run ends at ``--duration`` simulated
seconds after the motion starts, on Ctrl-C (SIGINT) or SIGTERM; every node then gets
SIGINT and the summary compares the live theta(t) with ``simulate`` of the same coefficients.
"""

from __future__ import annotations

import argparse
import math
import signal
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from finger_tap.commands.common import add_params_argument, parameters_from, positive
from finger_tap.errors import InputError
from finger_tap.model import Excitation, Parameters, load_coefficients
from finger_tap.model.parameters import default_parameters_path
from finger_tap.ros.processes import NodeProcess, ProcessGroup, ros_environment

if TYPE_CHECKING:
    from finger_tap.ros.observer import Observer

#: Live and offline theta must agree to this RMS, deg (issue 4).
AGREEMENT_LIMIT = 0.5


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bringup",
        help="run the excitation generator, simulator and optimizer nodes, then summarize",
        description="Start the excitation_generator, simulator and optimizer nodes (one process each, sim time "
                    "from the simulator's /clock), stop them after --duration simulated seconds of motion or on "
                    "Ctrl-C/SIGTERM, and compare the live motion with the offline simulation.",
    )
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
    p.add_argument("--record", metavar="FILE.mcap", help="also record every finger_tap topic (recorder node)")
    p.add_argument("--rerun", action="store_true",
                   help="also stream live to a Rerun viewer at 127.0.0.1:9876 (start one: rerun --bind 127.0.0.1)")
    p.set_defaults(func=run)


def node_processes(*, params_file: str, frequency: float, coefficients: str | None = None,
                   real_time_factor: float = 1.0, rate: float = 1000.0, publish_rate: float = 1000.0,
                   quick: bool = False, run_dir: str = "runs/bringup", listeners: int = 0) -> list[NodeProcess]:
    """The nodes of a bring-up (and of the launch file), in start order; one entry per process.

    The simulator comes first: the bring-up waits for its joint_states before starting the rest.
    The motion starts once ``listeners`` joint_states subscribers are matched (the simulator's
    ``wait_for_listeners``).
    """
    task = {"task.frequency": frequency}
    return [
        NodeProcess("simulator", {**task, "publish_clock": True, "real_time_factor": real_time_factor,
                                  "command_rate": rate, "publish_rate": publish_rate,
                                  "wait_for_listeners": listeners}, params_file),
        NodeProcess("excitation_generator", {**task, "use_sim_time": True, "rate": rate, "desired_rate": publish_rate,
                                             "coefficients_file": coefficients or ""}, params_file),
        NodeProcess("optimizer", {**task, "use_sim_time": True, "frequency": frequency,
                                  "solve_on_start": coefficients is None, "quick": quick,
                                  "output_file": str(Path(run_dir) / "coefficients.yaml")}, params_file),
    ]


def recorder_process(args: argparse.Namespace) -> NodeProcess | None:
    """The recorder for ``--record``/``--rerun`` (log times on the simulator's /clock), else None."""
    if not (args.record or args.rerun):
        return None
    return NodeProcess("recorder", {"output": str(Path(args.record).resolve()) if args.record else "",
                                    "rerun": bool(args.rerun), "use_sim_time": True})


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


def run(args: argparse.Namespace) -> int:
    params = parameters_from(args)
    duration = positive("--duration", args.duration)
    positive("--rate", args.rate)
    positive("--publish-rate", args.publish_rate)
    ratio = args.rate / args.publish_rate
    if ratio < 1.0 or abs(ratio - round(ratio)) > 1e-9:
        raise InputError(f"--publish-rate must divide --rate ({args.rate:g} Hz) a whole number of times, "
                         f"got {args.publish_rate:g} Hz")
    if not (math.isfinite(args.real_time_factor) and args.real_time_factor >= 0):
        raise InputError(f"--real-time-factor must be >= 0, got {args.real_time_factor!r}")
    excitation = None
    frequency = positive("--frequency", args.frequency) or params.task.frequency
    if args.coefficients:
        excitation = load_coefficients(args.coefficients, params.task.fourier_order)
        if args.frequency is not None and not math.isclose(args.frequency, excitation.frequency):
            raise InputError(f"--frequency {args.frequency:g} Hz disagrees with {args.coefficients} "
                             f"({excitation.frequency:g} Hz)")
        frequency = excitation.frequency
    params_file = str(Path(args.params).resolve()) if args.params else str(default_parameters_path())
    recorder = recorder_process(args)
    # the motion starts once the observer, the optimizer and a recorder all listen: none misses its start
    nodes = node_processes(params_file=params_file, frequency=frequency, coefficients=args.coefficients,
                           real_time_factor=args.real_time_factor, rate=args.rate, publish_rate=args.publish_rate,
                           quick=args.quick, run_dir=args.run_dir, listeners=2 + (recorder is not None))

    stop = _Stop()
    # rclpy only here: the other subcommands (and the launch file) must not need it to start
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from finger_tap.ros.observer import Observer

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    observer = Observer(params.task.fourier_order)
    group = ProcessGroup(args.run_dir, ros_environment())
    finished = False
    try:
        if recorder is not None:  # first: it subscribes to the contract topics before anything is published
            group.start_node(recorder)
            observer.spin_until(lambda: stop.signal is not None or bool(group.exited())
                                or observer.count_subscribers("joint_states") >= 2, args.timeout)
        group.start_node(nodes[0])
        observer.spin_until(lambda: stop.signal is not None or bool(group.exited())
                            or observer.count_publishers("joint_states") > 0, args.timeout)
        for node in nodes[1:]:
            group.start_node(node)
        pace = "lockstep" if args.real_time_factor == 0 else f"real time x{args.real_time_factor:g}"
        print(f"finger-tap bringup: {', '.join(group.processes)} running (logs in {args.run_dir}/); "
              f"{frequency:g} Hz, {pace}, {duration:g} s of motion", flush=True)
        finished = observer.spin_until(lambda: stop.signal is not None or bool(group.exited())
                                       or observer.simulated >= duration, args.timeout)
    finally:
        early = group.exited()
        if recorder is not None:  # the nodes first: the recorder then takes all they published
            group.send(signal.SIGINT, [n for n in group.processes if n != recorder.executable])
            observer.spin_until(lambda: set(group.exited()) >= set(group.processes) - {recorder.executable}, 15.0)
        statuses = group.stop(signal.SIGINT)
        stop.restore()
    reason = ("Ctrl-C" if stop.signal == signal.SIGINT else "SIGTERM" if stop.signal is not None
              else f"{', '.join(early)} exited early" if early else "end of --duration" if finished else "--timeout")
    print(f"stopped ({reason}); exit status: " + ", ".join(f"{n} {s}" for n, s in statuses.items()))
    summary(observer, excitation, params, args)
    observer.close()
    rclpy.try_shutdown()
    if recorder is not None:
        print("\n".join(line for line in group.log("recorder").splitlines() if line.startswith("recorder: ")))
    failed = [n for n, s in statuses.items() if s != 0]
    for name in failed:
        print(f"--- {name} log (last lines) ---\n" + "\n".join(group.log(name).splitlines()[-15:]))
    return 1 if failed else 0


def summary(observer: Observer, excitation: Excitation | None, params: Parameters, args: argparse.Namespace) -> None:
    """Print the live-versus-offline comparison for the set that drove the motion from its start."""
    if excitation is None and observer.coefficients:
        excitation = observer.coefficients[0][1]
    end = next((n for n, _ in observer.coefficients[1:]), len(observer.stamps))
    if excitation is None or end < 2:
        print("no motion to compare (no coefficients or no joint_states received)")
        return
    if observer.theta[0] != 0.0:
        print(f"the first joint_states received (t = {observer.stamps[0] * 1e-9:.6f} s, theta = {observer.theta[0]:.6g}"
              " rad) is not the initial state (motion started before the observer matched): comparison skipped")
        return
    if end < len(observer.stamps):
        print(f"a new coefficient set arrived after {end} samples: comparing the first set's stretch only")
    from finger_tap.ros.observer import compare_offline

    agreement = compare_offline(params, excitation, np.array(observer.stamps[:end]), np.array(observer.theta[:end]),
                                round(1e9 / args.publish_rate))
    for line in agreement.lines(AGREEMENT_LIMIT):
        print(line)
    if observer.cost is not None:
        j1, j2, j = observer.cost
        print(f"tracking_cost (last)   J1 {j1:.4g}  J2 {j2:.4g}  J {j:.4g}")
