"""The closed loop's scheduling without ROS: which boundary, the state predicted there, late plans dropped.

The independent fact: the simulator's own stepper, fed the generator's commands, reaches the
state the prediction gives at the new set's first sample, bit for bit.
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from finger_tap.loop.closed_loop import Observation, Scheduler
from finger_tap.loop.playback import NS, Player
from finger_tap.loop.stepper import Command, Stepper
from finger_tap.model import default_plant, load_coefficients
from finger_tap.optim import default_task

ROOT = Path(__file__).resolve().parents[1]
PLANT = default_plant()
TASK = default_task()
SIX = load_coefficients(ROOT / "config" / "coefficients_6hz.yaml")
MS = 1_000_000


def _played(seconds: float):
    player = Player(TASK, MS)
    player.play(SIX)
    batches = [player.due(now) for now in range(10 * MS, int(seconds * NS) + 1, 10 * MS)]
    u = np.concatenate([b.excitation for b in batches if b is not None])
    entry = replace(batches[0].announcements[0], source="/g")
    stepper = Stepper(PLANT, TASK, MS)
    stepper.follow(entry)
    stepper.receive([Command("/g", k + 1, (float(a), float(b))) for k, (a, b) in enumerate(u)])
    samples = stepper.step()
    return entry, stepper, {s.stamp_ns: s.state for s in samples}


def _scheduler(every=1):
    return Scheduler(PLANT, every=every, lead_ns=120 * MS, margin_ns=5 * MS)


def test_the_prediction_is_the_simulators_state_at_the_new_sets_first_sample():
    entry, _, states = _played(1.0)
    scheduler = _scheduler()
    now = entry.set_origin_ns + 3 * round(NS / 6) - 100 * MS  # 100 ms before the third boundary
    target = scheduler.target(entry, now)
    assert target is not None and target.boundary_ns == entry.set_origin_ns + round(3 * NS / 6)
    # the first sample whose middle is past the boundary (500 ms exactly: its own stamp)
    assert target.first_sample_ns == target.boundary_ns and target.phase == 0.0
    observed = now - now % MS
    predicted = scheduler.predict(entry, Observation(observed, states[observed]), target)
    np.testing.assert_array_equal(predicted.array, states[target.first_sample_ns])
    assert scheduler.target(entry, now + MS) is None  # started once
    assert scheduler.counts["started"] == 1


def test_a_boundary_between_samples_starts_at_the_sample_past_its_middle_and_every_n_periods():
    entry, _, states = _played(1.5)
    scheduler = _scheduler(every=2)
    assert scheduler.target(entry, entry.set_origin_ns + 100 * MS) is None  # 1st boundary: not one of every 2
    target = scheduler.target(entry, entry.set_origin_ns + 250 * MS)  # the 2nd is
    assert target.boundary_ns == entry.set_origin_ns + round(2 * NS / 6)
    # 333.33 ms: the sample at 333 ms (its middle, 333.5 ms, is past it) is the new set's first, as the Player says
    assert target.first_sample_ns - target.boundary_ns == pytest.approx(-MS / 3, abs=1)
    assert -0.5e-3 < target.phase < 0
    observed = target.first_sample_ns - 77 * MS
    predicted = scheduler.predict(entry, Observation(observed, states[observed]), target)
    np.testing.assert_array_equal(predicted.array, states[target.first_sample_ns])
    with pytest.raises(ValueError, match="sample grid"):
        scheduler.predict(entry, Observation(observed + 1, states[observed]), target)


def test_a_late_plan_is_dropped_and_counted():
    entry, _, _ = _played(0.5)
    scheduler = _scheduler()
    target = scheduler.target(entry, entry.set_origin_ns + 60 * MS)
    assert scheduler.in_time(target, target.first_sample_ns - 6 * MS)
    assert not scheduler.in_time(target, target.first_sample_ns - 5 * MS)
    assert scheduler.counts == {"started": 1, "published": 1, "dropped_late": 1}
    # too close to start at all: the boundary is skipped, the next one is taken later
    assert scheduler.target(entry, entry.set_origin_ns + 2 * round(NS / 6) - 4 * MS) is None


def test_the_warm_up_loads_every_kernel_a_closed_loop_re_plan_runs():
    """Compiled inside the first re-plans on a cold cache, the kernels took 26 s of a 0.45 s budget (no plan
    switched in for 28 s): after :func:`load_kernels` a prediction and a judged re-plan load nothing more."""
    code = """
from finger_tap.loop.closed_loop import Observation, Scheduler, load_kernels
from finger_tap.loop.playback import Playback
from finger_tap.model import default_plant
from finger_tap.model.excitation import read_coefficient_file
from finger_tap.optim import default_task
from finger_tap.optim.replan import ReplanSettings, replan
from finger_tap.population.worker import loaded_kernels
plant, task = default_plant(), default_task().replace(frequency=6.0)
load_kernels(plant, task)
before = loaded_kernels()
excitation, start = read_coefficient_file("config/coefficients_6hz_periodic.yaml", 7)
playback = Playback(excitation, 10**6, 10**6, 10**6, 1, start)
scheduler = Scheduler(plant, every=3, lead_ns=450 * 10**6, margin_ns=10**7)
target = scheduler.target(playback, 100 * 10**6)
state = scheduler.predict(playback, Observation(10**6, start.array), target)
replan(plant, task, excitation, state, 0.5, start_time=target.phase, horizon=3 * task.period,
       settings=ReplanSettings(iterations=8, rounds=2), judge_horizon=5 * task.period)
print(before, loaded_kernels())
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    before, after = (int(v) for v in out.stdout.split())
    assert before > 0 and after == before, (before, after)
