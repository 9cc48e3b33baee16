"""The README's ``ros2 run`` lines in any start order: one time line, the motion started on the task.

The nodes run as the README starts them (the shared parameter file, the generator with a coefficient
file, both on the wall clock, no other flag), in either order and some seconds apart, with and
without the optimizer. joint_states matched by stamp to desired_joint_states give the tracking;
the first joint_states is the task's start (theta_d(0), theta_d'(0)) at a period boundary; the
motion is the offline simulation of the same set from that start.
"""

from __future__ import annotations

import math
import signal
from pathlib import Path

import numpy as np
import pytest
import rclpy

from finger_tap.commands.bringup import AGREEMENT_LIMIT
from finger_tap.model import default_plant, load_coefficients
from finger_tap.optim import default_task
from finger_tap.ros.observer import Observer, compare_offline
from finger_tap.ros.processes import NodeProcess, ProcessGroup, ros_environment, unique_domain_id

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
PARAMS = str(ROOT / "config" / "finger.yaml")
COEFFICIENTS = str(ROOT / "config" / "coefficients_6hz.yaml")
SIX = load_coefficients(COEFFICIENTS)
#: Simulated seconds of motion compared.
MOTION = 10.0
_SALT = iter(range(3000, 4000))


@pytest.mark.parametrize("first, gap, optimizer", [
    ("simulator", 0.0, False), ("simulator", 3.0, False), ("excitation_generator", 0.0, False),
    ("excitation_generator", 3.0, True)], ids=["simulator first", "simulator 3 s first", "generator first",
                                               "generator 3 s first, optimizer"])
def test_any_start_order_gives_one_time_line_and_the_tasks_start(monkeypatch, tmp_path, first, gap, optimizer):
    domain = unique_domain_id(next(_SALT))
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    nodes = {"simulator": NodeProcess("simulator", {}, PARAMS),
             "excitation_generator": NodeProcess("excitation_generator", {"coefficients_file": COEFFICIENTS}, PARAMS)}
    order = [first, *(n for n in nodes if n != first)]
    rclpy.init()
    observer = Observer()
    group = ProcessGroup(tmp_path, ros_environment(domain))
    try:
        if optimizer:  # as the README starts it, solving nothing (its solve is the generator's file here)
            group.start_node(NodeProcess("optimizer", {"frequency": 6.0, "solve_on_start": False}, PARAMS))
        group.start_node(nodes[order[0]])
        waited = rclpy.clock.Clock()
        t0 = waited.now()
        observer.spin_until(lambda: (waited.now() - t0).nanoseconds * 1e-9 >= gap, gap + 5)
        group.start_node(nodes[order[1]])
        assert observer.spin_until(lambda: observer.simulated >= MOTION or bool(group.exited()), 240), \
            group.log("simulator")
        statuses = group.stop(signal.SIGINT)
    finally:
        group.stop(signal.SIGKILL, grace=1.0)
        observer.close()
        rclpy.try_shutdown()
    assert all(s == 0 for s in statuses.values()), statuses
    playback = observer.schedule[0][1]
    stamps, theta = observer.stamps, observer.theta
    # the first joint_states is the task's start, at a period boundary of the set, on the generator's clock
    task = default_task().matching(SIX)
    assert playback.on_boundary(int(stamps[0]))
    assert theta[0] == 0.0 and observer.omega[0] == pytest.approx(2 * math.pi * 6.0 * 0.31, rel=1e-12)
    assert "motion starts" in group.log("simulator")
    # one time line: every joint_states stamp is a desired_joint_states stamp
    desired = observer.desired[0]
    both = stamps[(stamps >= desired[0]) & (stamps <= desired[-1])]
    assert both.size > 0.9 * MOTION * 1000 and set(both.tolist()) <= set(desired.tolist())
    # the motion is the offline simulation of the set from the task's start, and tracks as it does
    start = task.start_state(default_plant(), SIX)
    assert start.omega == pytest.approx(2 * math.pi * 6.0 * 0.31)
    agreement = compare_offline(default_plant(), default_task(), SIX, start, stamps, theta, 1_000_000)
    assert agreement.difference_rms <= AGREEMENT_LIMIT and agreement.missing == 0, agreement
    samples, tracking = observer.tracking()
    assert samples > 0.9 * MOTION * 1000
    assert tracking == pytest.approx(agreement.offline_tracking_rms, abs=0.1)
    assert np.all(np.diff(stamps) == 1_000_000)
