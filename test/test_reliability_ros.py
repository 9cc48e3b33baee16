"""Hostile input against real node processes: floods of bad commands, malformed joint_states, a foreign /clock.

Each test starts the nodes, lets a hostile node (test/fixtures/hostile.py) do its worst, and checks
what a user would look at: the 1 kHz stream goes on at its rate without a gap, the motion stays the
offline simulation's, the rejections are counted, memory stays bounded, time never runs backwards.
"""

from __future__ import annotations

import re
import signal

import numpy as np
import pytest
from fixtures.flood import flood_run, hostile, start, wait_for

from finger_tap.commands.bringup import AGREEMENT_LIMIT

pytestmark = [pytest.mark.ros, pytest.mark.slow]

#: Resident memory a flood may add to the simulator, bytes: the polled queue holds 2000 messages
#: (finger_tap.ros.qos.POLLED), 160 MB of 10000-value arrays, plus the middleware's own buffers. Measured
#: under the huge flood (24 December): +82 to +137 MB over 5 to 30 s, flat (it grew +288, +454, +625 MB
#: before the rejections stopped keeping their batch alive: test_nodes_messages.py).
MEMORY_BOUND = 300e6

#: Share of a flood's messages that may never reach the simulator (sequence gaps: the transport, or the polled
#: reader's bounded history, dropped them): 80 kB messages at 5 kHz (400 MB/s) lost 4-8.3 % in 4 runs on a quiet
#: 2-core machine (margin 2.4x); the 52-byte kinds, below 5 %.
NEVER_ARRIVED = {"huge": 0.2}


@pytest.mark.parametrize("kind", ["short", "nan", "range", "huge", "garbage", "foreign"])
def test_a_5khz_flood_of_bad_commands_leaves_the_loop_intact(loop, tmp_path, kind):
    group, observer = loop
    run = flood_run(group, observer, tmp_path, kind)
    # the stream went on without a gap (its rate during the flood is a timing: benchmarks/bench_flood.py)
    assert run.samples > 0.5 * 3000, run
    assert run.steps == {1_000_000} and run.statuses["simulator"] == 0
    # no valid command displaced: none lost, none held; every bad one that arrived counted, and the ones that did
    # not reported: never arrived (a reliable writer 1000 deep at 5 kHz cannot repair every dropped sample), or sent
    # before the simulator matched the hostile publisher (which may match it first: the flood then lost its first
    # 301 of 15000 under load 8, and the count fell 24 and 73 short in two CI runs), at most its first now
    # (hostile.py floods once its first message is acknowledged)
    assert " 0 held for lack of commands, 0 lost in transport" in run.log, run.log
    pattern = (r"(\d+) from another publisher" if kind == "foreign"
               else r"rejected (\d+) messages \(muscle_excitation: \1\)")
    counted = re.search(pattern, run.log)
    assert run.acked and counted and run.before_first_seen <= 1, run.log
    assert int(counted[1]) + run.never_arrived + run.before_first_seen == run.published, run.log
    assert run.never_arrived < NEVER_ARRIVED.get(kind, 0.05) * run.published, run.log
    # the motion is the offline simulation's, and memory stayed bounded
    # (RMS to the bring-up's limit, measured 0.04-0.06 deg under floods at load 6; at most the 0.5 deg)
    assert run.agreement.difference_rms <= AGREEMENT_LIMIT and run.agreement.difference_max < 0.5, run.agreement
    assert run.grown < MEMORY_BOUND, f"simulator grew by {run.grown / 1e6:.0f} MB"


def test_malformed_joint_states_are_counted_and_the_observer_goes_on(loop, tmp_path):
    """A JointState with no position (any node may publish one) used to end the bring-up with an IndexError."""
    group, observer = loop
    start(group, observer, tmp_path)
    for kind in ("empty_joint", "nan_joint"):
        proc = hostile(kind, "--rate", "200", "--duration", "1")
        wait_for(observer, proc, "published")
    assert observer.spin_until(lambda: observer.rejections.total >= 400, 30), observer.rejections.counts
    assert observer.rejections.counts == {"joint_states": 400}
    n = observer.received
    assert observer.spin_until(lambda: observer.received > n + 200, 30)  # and it still takes the real ones


def test_a_backwards_clock_from_another_node_is_reported_and_time_never_runs_back(loop, tmp_path):
    """/clock published backwards at 100 Hz for 6 s by another node, during a lockstep run (long enough for the
    simulator to discover its publisher on 2 loaded cores)."""
    group, observer = loop
    start(group, observer, tmp_path, real_time_factor=0.0, publish_rate=100.0)
    proc = hostile("clock_backwards", "--rate", "100", "--duration", "6")  # the generator on sim time
    wait_for(observer, proc, "published")
    reached = observer.simulated
    assert observer.spin_until(lambda: observer.simulated > reached + 5.0, 120), "the loop did not recover"
    group.stop(signal.SIGINT)
    assert "'/hostile_clock_backwards' also publishes /clock" in group.log("simulator")
    assert "not on this clock" in group.log("simulator")  # the grid the generator started at 1000 s: refused
    assert "time went backwards" in group.log("excitation_generator")
    assert np.all(np.diff(observer.stamps) > 0)
    # the generator's stamps go back only where it announced a new time line (a reset after 2 s behind), as its log
    # says: a subscriber may miss one of the announcements that follow each other in the fault (the schedule is latched
    # with depth 1)
    desired = observer.desired[0]
    back = desired[1:][np.diff(desired) <= 0]
    announced = {round(float(t) * 1e9) for t in re.findall(r"playing [\d.]+ Hz from t = ([\d.]+) s",
                                                            group.log("excitation_generator"))}
    period = int(np.median(np.diff(desired)))  # desired_joint_states lie on their own grid: the first at or after it
    assert desired.size > 100 and all(any(0 <= b - a < period for a in announced) for b in back), (back, announced)
