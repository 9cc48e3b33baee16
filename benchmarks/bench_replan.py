"""Re-planning: one period at 6 Hz from perturbed states, warm-started at the optimum, by a deadline.

Target (issue 14): p99 wall time <= 50 ms with the simulator node running beside it. Each
re-plan starts from a state on the 6 Hz optimum's motion (a random phase of its second and
third periods) pushed by N(0, 0.02 rad) in theta and N(0, 0.3 rad/s) in omega, and optimizes
the next period. Runs twice: alone, then with the bring-up's simulator and excitation
generator running at real time (1 kHz) as separate processes, as the closed loop would.
Prints wall-time percentiles, how often the deadline (not the schedule) ended the rounds, and
the J gained over the previous plan from the same state.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

from finger_tap.model import State, default_plant, load_coefficients
from finger_tap.optim import default_task
from finger_tap.optim.replan import replan

ROOT = Path(__file__).resolve().parents[1]
COEFFICIENTS = ROOT / "config" / "coefficients_6hz.yaml"
#: The re-plan's deadline, s (its reserve covers the iteration under way and the final evaluation).
DEADLINE = 0.040
TARGET = 0.050
REPLANS = 300


def _load() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def _starts(n: int, seed: int = 0) -> list[tuple[float, State]]:
    """(t0, perturbed state at t0) on the 6 Hz optimum's motion."""
    plant, previous = default_plant(), load_coefficients(COEFFICIENTS)
    task = default_task().matching(previous)
    run = task.simulate(plant, previous, t_end=3 * task.period)
    rng = np.random.default_rng(seed)
    out = []
    for i in rng.integers(run.t.size // 3, run.t.size - 1, n):
        x = run.state(int(i)).array + np.array([rng.normal(0, 0.02), rng.normal(0, 0.3), 0, 0, 0, 0])
        out.append((float(run.t[i]), State(x)))
    return out


def measure(label: str) -> None:
    plant, previous = default_plant(), load_coefficients(COEFFICIENTS)
    task = default_task().matching(previous)
    starts = _starts(REPLANS)
    for t0, start in starts[:3]:  # warm: every compiled path (rounds, Jacobians) loaded before timing
        replan(plant, task, previous, start, 5.0, start_time=t0)
    load = _load()
    wall, gain, stopped, iterations = [], [], 0, []
    for t0, start in starts:
        tic = time.perf_counter()
        plan = replan(plant, task, previous, start, DEADLINE, start_time=t0)
        wall.append(time.perf_counter() - tic)
        gain.append(1.0 - plan.J / plan.previous_cost)
        stopped += not plan.converged
        iterations.append(plan.sqp_iterations)
    ms = 1e3 * np.array(wall)
    print(f"{label}: {REPLANS} re-plans of one period at 6 Hz, deadline {DEADLINE * 1e3:g} ms: wall p50 "
          f"{np.percentile(ms, 50):.1f}, p90 {np.percentile(ms, 90):.1f}, p99 {np.percentile(ms, 99):.1f}, "
          f"max {ms.max():.1f} ms [target p99 <= {TARGET * 1e3:g}]; stopped by the deadline {stopped}/{REPLANS}; "
          f"SLSQP iterations median {np.median(iterations):g}; J below the previous plan's from the same state: "
          f"median {100 * np.median(gain):.1f} %, min {100 * min(gain):.2f} %; load {load} -> {_load()}", flush=True)


def with_nodes() -> None:
    """The same, with the simulator and excitation generator running at real time beside it."""
    import rclpy

    from finger_tap.commands.bringup import node_processes
    from finger_tap.ros.domains import lease_domain
    from finger_tap.ros.observer import Observer
    from finger_tap.ros.processes import ProcessGroup, ros_environment

    os.environ["ROS_DOMAIN_ID"] = str(lease_domain().domain_id)  # leased until this process ends
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rclpy.init()
    with tempfile.TemporaryDirectory() as tmp:
        observer = Observer("bench_replan_observer")
        group = ProcessGroup(Path(tmp) / "nodes", ros_environment())
        try:
            nodes = node_processes(params_file=str(ROOT / "config" / "finger.yaml"), frequency=6.0,
                                   coefficients=str(COEFFICIENTS), run_dir=tmp)
            for node in nodes[:2]:  # the simulator, then the generator (no optimizer node: this process re-plans)
                group.start_node(node)
                if node is nodes[0] and not observer.spin_until(
                        lambda: observer.count_publishers("joint_states") > 0, 120):
                    raise RuntimeError("no simulator within 120 s:\n" + group.log("simulator")[-2000:])
            if not observer.spin_until(lambda: observer.received > 2000, 180):
                raise RuntimeError("no motion within 180 s:\n" + group.log("simulator")[-2000:])
            measure("with the simulator and generator nodes at 1 kHz real time")
        finally:
            group.stop()
            observer.close()
            rclpy.shutdown()


def main() -> None:
    measure("alone")
    with_nodes()


if __name__ == "__main__":
    main()
