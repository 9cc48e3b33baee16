"""ROS loop speed: joint_states rate, jitter and CPU at 1 kHz real time; lockstep speed-up of the three nodes.

Lockstep runs twice, with commands at 1 kHz: joint_states, muscle_states and desired_joint_states
at 1 kHz (the defaults), and at 100 Hz (the fast configuration, ``--publish-rate 100``); each
prints the CPU per simulated second, which does not depend on what else the machine runs.

``python -m benchmarks bench_ros`` (or ``make bench``). Environment: ``FINGER_TAP_BENCH_SECONDS``
(wall seconds of the real-time run, default 60) and ``FINGER_TAP_BENCH_LOCKSTEP`` (simulated
seconds of the lockstep run, default 60). Uses its own ROS_DOMAIN_ID, localhost discovery.
"""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from finger_tap.commands.bringup import node_processes
from finger_tap.ros.domains import lease_domain
from finger_tap.ros.observer import Observer
from finger_tap.ros.processes import ProcessGroup, ros_environment

ROOT = Path(__file__).resolve().parents[1]
PARAMS = str(ROOT / "config" / "finger.yaml")
COEFFICIENTS = str(ROOT / "config" / "coefficients_6hz.yaml")
TICK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far, s (/proc/PID/stat)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


def start_loop(group: ProcessGroup, observer: Node, spin_once: Callable[[], None], run_dir: str,
               real_time_factor: float, publish_rate: float = 1000.0) -> None:
    """The bring-up's three nodes, the simulator first (once ``observer``, spun by ``spin_once``, sees it)."""
    nodes = node_processes(params_file=PARAMS, frequency=6.0, coefficients=COEFFICIENTS,
                           real_time_factor=real_time_factor, publish_rate=publish_rate, run_dir=run_dir)
    group.start_node(nodes[0])
    deadline = time.monotonic() + 120
    while observer.count_publishers("joint_states") == 0 and time.monotonic() < deadline:
        spin_once()
    for node in nodes[1:]:
        group.start_node(node)


def percentiles(x: np.ndarray) -> str:
    return ", ".join(f"p{q:g} {np.percentile(x, q):.3f}" for q in (50, 90, 99, 99.9)) + f", max {x.max():.3f}"


def real_time(seconds: float, tmp: str) -> None:
    """joint_states at 1000 Hz, real_time_factor 1: rate, arrival jitter and CPU per node."""
    observer = Observer("bench_observer")
    group = ProcessGroup(Path(tmp) / "real_time", ros_environment())
    try:
        start_loop(group, observer, lambda: observer.executor_.spin_once(timeout_sec=0.05), tmp, 1.0)
        if not observer.spin_until(lambda: observer.received > 2000, 180):  # warm: motion started, JIT loaded
            raise RuntimeError("no motion within 180 s:\n" + group.log("simulator")[-2000:])
        n0, cpu0 = observer.received, {n: cpu_seconds(p.pid) for n, p in group.processes.items()}
        wall0 = time.monotonic()
        observer.spin_until(lambda: time.monotonic() - wall0 >= seconds, seconds + 60)
        wall = time.monotonic() - wall0
        cpu = {n: (cpu_seconds(p.pid) - cpu0[n]) / wall for n, p in group.processes.items()}
        n1 = observer.received
    finally:
        group.stop()
        observer.close()
    stamps = np.array(observer.stamps[n0:n1], dtype=np.int64)
    arrivals = np.array(observer.arrivals[n0:n1])
    rate = (stamps.size - 1) / (arrivals[-1] - arrivals[0])
    sim_rate = (stamps[-1] - stamps[0]) * 1e-9 / (arrivals[-1] - arrivals[0])
    lateness = (arrivals - arrivals[0]) - (stamps - stamps[0]) * 1e-9
    lateness -= lateness.min()
    print(f"real time, 1 kHz, {wall:.1f} s wall: {stamps.size} joint_states received, {rate:.1f} msg/s "
          f"({100 * (rate / 1000 - 1):+.2f} % of 1000 Hz); simulated/wall {sim_rate:.4f}")
    print(f"  inter-arrival ms: {percentiles(np.diff(arrivals) * 1e3)}")
    print(f"  lateness vs stamp ms (0 = earliest): {percentiles(lateness * 1e3)}")
    print("  CPU, % of one core: " + ", ".join(f"{n} {100 * c:.1f}" for n, c in cpu.items()))
    print("  simulator: " + next((line.split("]: ")[-1] for line in group.log("simulator").splitlines()
                                  if "command intervals" in line), "no statistics logged"))


def lockstep(simulated: float, tmp: str, publish_rate: float) -> None:
    """real_time_factor 0: simulated seconds per wall second of the three nodes together (watching /clock)."""
    watcher = Node("bench_clock")
    clock: list[tuple[float, int]] = []
    watcher.create_subscription(Clock, "/clock", lambda m: clock.append(
        (time.monotonic(), m.clock.sec * 1_000_000_000 + m.clock.nanosec)),
        QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
    group = ProcessGroup(Path(tmp) / f"lockstep_{publish_rate:g}", ros_environment())
    try:
        start_loop(group, watcher, lambda: rclpy.spin_once(watcher, timeout_sec=0.05), tmp, 0.0, publish_rate)
        deadline = time.monotonic() + 180
        while (not clock or clock[-1][1] < 2e9) and time.monotonic() < deadline:  # 2 s simulated to warm up
            rclpy.spin_once(watcher, timeout_sec=0.05)
        k0, cpu0 = len(clock), {n: cpu_seconds(p.pid) for n, p in group.processes.items()}
        target = clock[-1][1] + simulated * 1e9
        while clock[-1][1] < target and time.monotonic() < deadline + simulated * 10:
            rclpy.spin_once(watcher, timeout_sec=0.05)
        (w0, s0), (w1, s1) = clock[k0], clock[-1]
        cpu = {n: (cpu_seconds(p.pid) - cpu0[n]) / (w1 - w0) for n, p in group.processes.items()}
    finally:
        group.stop()
        watcher.destroy_node()
    print(f"lockstep, 1 kHz commands, joint_states at {publish_rate:g} Hz: {(s1 - s0) * 1e-9:.1f} s simulated "
          f"in {w1 - w0:.2f} s wall = {(s1 - s0) * 1e-9 / (w1 - w0):.1f}x real time")
    print("  CPU, % of one core: " + ", ".join(f"{n} {100 * c:.1f}" for n, c in cpu.items()))
    # CPU per simulated second is what the nodes cost, whatever else the machine runs
    speed = (s1 - s0) * 1e-9 / (w1 - w0)
    print("  CPU per simulated s, ms: " + ", ".join(f"{n} {1e3 * c / speed:.1f}" for n, c in cpu.items())
          + f"; total {1e3 * sum(cpu.values()) / speed:.1f}")


def main() -> None:
    os.environ["ROS_DOMAIN_ID"] = str(lease_domain().domain_id)  # leased until this process ends
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    rclpy.init()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            real_time(float(os.environ.get("FINGER_TAP_BENCH_SECONDS", 60)), tmp)
            for publish_rate in (1000.0, 100.0):
                lockstep(float(os.environ.get("FINGER_TAP_BENCH_LOCKSTEP", 60)), tmp, publish_rate)
    finally:
        rclpy.try_shutdown()
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
