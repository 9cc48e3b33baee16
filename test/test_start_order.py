"""The README's ``ros2 run`` lines in any start order: one time line, the motion started on the set's start.

The nodes run as the README starts them (the shared parameter file, the generator with the
periodic 6 Hz coefficient file, both on the wall clock, no other flag), in either order and some
seconds apart, with and without the optimizer; and once with the paper's 3-cycle set.
joint_states matched by stamp to desired_joint_states give the tracking (issue 10's target: 1.5
deg RMS over 10 s at 6 Hz); the first joint_states is the set's start (the cycle's state the file
names, or the task's theta_d(0), theta_d'(0)) at a period boundary; the motion is the offline
simulation of the same set from that start.
"""

from __future__ import annotations

import math
import re
import signal
from pathlib import Path

import numpy as np
import pytest
import rclpy

from finger_tap.commands.bringup import AGREEMENT_LIMIT
from finger_tap.model import default_plant
from finger_tap.model.excitation import read_coefficient_file
from finger_tap.optim import default_task
from finger_tap.ros.observer import Observer, compare_offline
from finger_tap.ros.processes import NodeProcess, ProcessGroup, ros_environment

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
PARAMS = str(ROOT / "config" / "finger.yaml")
#: The README's file: the periodic 6 Hz optimum with its cycle's start state; and the paper's 3-cycle optimum,
#: which starts on the task (theta_d(0), theta_d'(0)) and drifts to another cycle when played on.
PERIODIC = str(ROOT / "config" / "coefficients_6hz_periodic.yaml")
TRANSIENT = str(ROOT / "config" / "coefficients_6hz.yaml")
#: Simulated seconds of motion compared.
MOTION = 10.0
#: Issue 10's target: joint_states matched by stamp to desired_joint_states over 10 s at 6 Hz, deg RMS.
TRACKING_TARGET = 1.5


@pytest.mark.parametrize("first, gap, optimizer, coefficients", [
    ("simulator", 0.0, False, PERIODIC), ("simulator", 3.0, False, PERIODIC),
    ("excitation_generator", 0.0, False, PERIODIC), ("excitation_generator", 3.0, True, PERIODIC),
    ("excitation_generator", 0.0, False, TRANSIENT)],
    ids=["simulator first", "simulator 3 s first", "generator first", "generator 3 s first, optimizer",
         "generator first, 3-cycle set"])
def test_any_start_order_gives_one_time_line_and_the_sets_start(ros_domain, tmp_path, first, gap, optimizer,
                                                                 coefficients):
    nodes = {"simulator": NodeProcess("simulator", {}, PARAMS),
             "excitation_generator": NodeProcess("excitation_generator", {"coefficients_file": coefficients},
                                                 PARAMS)}
    order = [first, *(n for n in nodes if n != first)]
    rclpy.init()
    observer = Observer()
    group = ProcessGroup(tmp_path, ros_environment())
    try:
        if optimizer:  # beside them, not solving: a solve's set would switch in mid-window (test_nodes_ros)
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
    excitation, named_start = read_coefficient_file(coefficients)
    task = default_task().matching(excitation)
    start = task.start_state(default_plant(), excitation) if named_start is None else named_start
    # the motion starts at a period boundary of the set, on the generator's clock, from the set's start (the file's
    # cycle state, or the task's theta_d(0), theta_d'(0)): its first joint_states, unless this subscriber matched
    # the simulator's publisher only after it (discovery on 2 loaded cores, generator first: seconds)
    seconds, fraction = re.search(r"motion starts at t = (\d+)\.(\d+) s", group.log("simulator")).groups()
    began = int(seconds) * 10**9 + int(fraction.ljust(9, "0"))
    assert playback.on_boundary(began) and began <= stamps[0] < began + 5 * 10**9, (began, stamps[0])
    if stamps[0] == began:
        assert theta[0] == start.theta and observer.omega[0] == start.omega
    if named_start is None:
        assert start.theta == 0.0 and start.omega == pytest.approx(2 * math.pi * 6.0 * 0.31, rel=1e-12)
    # one time line: every joint_states stamp is a desired_joint_states stamp
    desired = observer.desired[0]
    both = stamps[(stamps >= desired[0]) & (stamps <= desired[-1])]
    overlap_ms = (min(stamps[-1], desired[-1]) - max(stamps[0], desired[0])) * 1e-6  # either may be matched late
    assert overlap_ms > 5000 and both.size > 0.9 * overlap_ms and set(both.tolist()) <= set(desired.tolist())
    # the motion is the offline simulation of the set from that start, and tracks as it does
    agreement = compare_offline(default_plant(), default_task(), excitation, start, stamps, theta, 1_000_000,
                                start_ns=began)
    assert agreement.difference_rms <= AGREEMENT_LIMIT, agreement
    assert agreement.missing == (stamps[0] - began) // 1_000_000, agreement
    samples, tracking = observer.tracking()
    assert samples > 0.9 * overlap_ms  # matched by stamp over the span both streams were seen
    # tracked as the offline motion tracks over that same span (the 3-cycle set drifts: a later span tracks worse)
    seen = (stamps >= desired[0]) & (stamps <= desired[-1])
    same_span = compare_offline(default_plant(), default_task(), excitation, start, stamps[seen], theta[seen],
                                1_000_000, start_ns=began)
    assert tracking == pytest.approx(same_span.offline_tracking_rms, abs=0.1)
    if named_start is not None:  # the steady cycle: the target holds (the 3-cycle set drifts to 2 deg by 10 s)
        assert tracking < TRACKING_TARGET, tracking
    assert np.all(np.diff(stamps) == 1_000_000)
