"""Closed loop over ROS at 6 Hz (issue 12): started in either order 5 s apart, and after ``~/reset`` mid-run.

Each scenario runs the bring-up's three nodes (paced, real time, the periodic 6 Hz optimum,
the optimizer in closed loop re-planning every 3 periods) and prints the tracking per 1 s
window of the motion (joint_states matched by stamp to desired_joint_states), the worst
window from 2 s after the start (or the reset) on, against the issue's 1.0 deg, the
joint_states received per wall second (1000 at real time), and the re-plan statistics.
``python -m benchmarks bench_closed_loop`` (or ``make bench``);
``FINGER_TAP_BENCH_MOTION`` sets the simulated seconds per scenario (default 20). Own
ROS_DOMAIN_ID, localhost discovery.
"""

from __future__ import annotations

import os
import signal
import tempfile
import time
from pathlib import Path

import numpy as np
import rclpy
from std_srvs.srv import Trigger

from finger_tap.commands.bringup import node_processes
from finger_tap.ros.domains import lease_domain
from finger_tap.ros.observer import Observer
from finger_tap.ros.processes import ProcessGroup, ros_environment

ROOT = Path(__file__).resolve().parents[1]
PARAMS = str(ROOT / "config" / "finger.yaml")
PERIODIC = str(ROOT / "config" / "coefficients_6hz_periodic.yaml")
#: The issue's target: every 1 s window this long after the start (or the reset) within TARGET deg RMS.
RECOVERY = 2.0
TARGET = 1.0
#: ~/reset this long into the motion, simulated s.
RESET_AT = 10.0


def scenario(name: str, first: str, gap: float, reset: bool, motion: float, run_dir: str) -> None:
    """One run: ``first`` started ``gap`` wall s before the other two; ``reset`` calls ~/reset at RESET_AT."""
    lease = lease_domain()
    domain = lease.domain_id
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    rclpy.init()
    observer = Observer(replans=True)
    group = ProcessGroup(Path(run_dir) / name.replace(" ", "_"), ros_environment(domain))
    nodes = {n.executable: n for n in node_processes(params_file=PARAMS, frequency=6.0, coefficients=PERIODIC,
                                                     closed_loop=True, run_dir=run_dir)}
    reset_ns = None
    try:
        group.start_node(nodes[first])
        began = time.monotonic()
        observer.spin_until(lambda: time.monotonic() - began >= gap, gap + 1)
        for node in (n for k, n in nodes.items() if k != first):
            group.start_node(node)
        if reset:
            observer.spin_until(lambda: observer.simulated >= RESET_AT or bool(group.exited()), 240)
            client = observer.create_client(Trigger, "/simulator/reset")
            client.wait_for_service(timeout_sec=30)
            future = client.call_async(Trigger.Request())
            observer.spin_until(future.done, 30)
            reset_ns = int(observer.stamps[-1])
            print(f"  {future.result().message}")
        observer.spin_until(lambda: observer.simulated >= 1.0 or bool(group.exited()), 240)
        counted = observer.received, time.monotonic()  # joint_states per wall s, from 1 s of motion on
        observer.spin_until(lambda: observer.simulated >= motion or bool(group.exited()), 240)
        rate = (observer.received - counted[0]) / (time.monotonic() - counted[1])
        group.stop(signal.SIGINT)
    finally:
        group.stop(signal.SIGKILL, grace=1.0)
        starts, rms = observer.tracking_windows(1.0)
        stats = list(observer.replans)
        origin = int(observer.stamps[0]) if observer.stamps.size else 0
        observer.close()
        rclpy.try_shutdown()
        lease.release()
    since = (reset_ns - origin) * 1e-9 if reset_ns is not None else 0.0
    judged = rms[starts >= since + RECOVERY - 1e-9]
    print("  tracking per 1 s window, deg RMS: " + " ".join(f"{t:g}:{r:.2f}" for t, r in zip(starts, rms,
                                                                                          strict=True)))
    verdict = "met" if judged.size and judged.max() <= TARGET else "MISSED"
    print(f"  worst window from {since + RECOVERY:g} s on: {judged.max():.3f} deg ({verdict}, target {TARGET:g}); "
          f"joint_states {rate:.1f} per wall s")
    if stats:
        wall = np.array([r["wall_time"] for r in stats]) * 1e3
        last = stats[-1]
        print(f"  re-plans {len(stats)}: {last['published']:.0f} published, {last['dropped']:.0f} dropped late, "
              f"{last['kept']:.0f} kept; wall p50 {np.percentile(wall, 50):.0f} ms, "
              f"p99 {np.percentile(wall, 99):.0f} ms")


def main() -> None:
    motion = float(os.environ.get("FINGER_TAP_BENCH_MOTION", "20"))
    with tempfile.TemporaryDirectory() as tmp:
        for name, first, gap, reset in (("simulator first 5 s", "simulator", 5.0, False),
                                        ("generator first 5 s", "excitation_generator", 5.0, False),
                                        ("reset mid-run", "simulator", 0.0, True)):
            print(f"{name}:", flush=True)
            scenario(name, first, gap, reset, motion, tmp)


if __name__ == "__main__":
    main()
