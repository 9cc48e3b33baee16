"""The closed loop over ROS: re-plans from the live state reach the generator at their boundary or not at all."""

from __future__ import annotations

import math
import re
import signal
from pathlib import Path

import pytest
from test_nodes_ros import start, wait_motion

pytestmark = [pytest.mark.ros, pytest.mark.slow]
PERIODIC = str(Path(__file__).resolve().parents[1] / "config" / "coefficients_6hz_periodic.yaml")
OBSERVER_OPTIONS = {"replans": True}  #: the loop fixture's Observer (test/conftest.py) takes replan_stats


def test_plans_switch_at_their_boundary_and_late_ones_are_dropped(loop, tmp_path):
    group, observer = loop
    start(group, observer, tmp_path, ("excitation_generator", "optimizer"), coefficients=PERIODIC, closed_loop=True)
    wait_motion(observer, group, 6.0, timeout=240)
    statuses = group.stop(signal.SIGINT)
    assert statuses == {"simulator": 0, "excitation_generator": 0, "optimizer": 0}, statuses
    stats = list(observer.replans)
    assert stats, "no replan_stats"
    last = stats[-1]
    # one message per finished re-plan (one dropped before it could start sends none)
    assert last["published"] + last["dropped"] + last["kept"] >= len(stats)
    assert all(r["wall_time"] > 0 and math.isfinite(r["J"]) for r in stats)
    # the motion starts from the file's periodic start state, announced with the set; every re-plan carries it on,
    # for a motion restarted with the plan (~/reset, a simulator joining late): the task's theta_d(0) with rested
    # muscles is 40 deg RMS off the 6 Hz cycle
    cycle = observer.schedule[0][1].start
    assert cycle is not None
    assert all(p.start is not None and (p.start.array == cycle.array).all() for _, p in observer.schedule[1:])
    # every later set starts at a boundary a re-plan was made for and published: never a period late
    counts = [0.0] + [r["published"] for r in stats]
    steps = zip(stats, counts[:-1], counts[1:], strict=True)
    published = {round(r["boundary_time"] * 1e9) for r, before, after in steps if after > before}
    switches = [p.set_origin_ns for _, p in observer.schedule[1:]]
    # replan_stats is volatile: the observer may match it after the first plans (CI: the plan for 3.501 s switched in,
    # its stats unseen), so the switches judged are those from the first boundary whose stats it received
    seen_from = round(stats[0]["boundary_time"] * 1e9) - 1
    judged = [s for s in switches if s >= seen_from]
    assert all(any(abs(s - b) <= 1 for b in published) for s in judged), (judged, sorted(published))
    # the generator played each published plan at its boundary or dropped it: late, or for a boundary not playing
    dropped = re.search(r"dropped: (\d+) late, (\d+) off", group.log("excitation_generator"))
    late, off = (int(v) for v in dropped.groups()) if dropped else (0, 0)
    assert len(switches) + late + off <= last["published"]  # the counter counts every plan, its stats seen or not
    assert "re-plans started" in group.log("optimizer")


def test_the_observer_keeps_the_motions_first_set_and_its_end_over_any_number_of_switches(loop):
    """A 60 s closed loop switches about 120 times: keeping only the last 100 entries lost the set that started the
    motion, and the bring-up skipped its live-versus-offline comparison."""
    from finger_tap.loop.playback import Playback
    from finger_tap.model import load_coefficients
    from finger_tap.ros.messages import schedule_message

    _, observer = loop
    six = load_coefficients(PERIODIC)
    origins = [10 ** 6 + k * 500 * 10 ** 6 for k in range(150)]
    for origin in origins:
        observer._on_schedule(schedule_message(Playback(six, origin, 10 ** 6, 10 ** 6, 1)))
    kept = [p.set_origin_ns for _, p in observer.schedule]
    assert kept[:2] == origins[:2] and kept[2:] == origins[-98:]
