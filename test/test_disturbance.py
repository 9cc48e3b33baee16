"""An external torque on the joint: the dynamics' input and the simulator loop's held disturbance, without ROS.

Independent facts: a short torque pulse changes the angular velocity by its impulse over the
inertia (tau dt / I); a zero torque changes nothing, bit for bit; a torque holds from the first
command interval at or after its stamp until the next one.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from finger_tap.loop.playback import NS, Player
from finger_tap.loop.stepper import Command, Stepper
from finger_tap.model import default_plant, load_coefficients
from finger_tap.model import layout as L
from finger_tap.optim import default_task

ROOT = Path(__file__).resolve().parents[1]
PLANT = default_plant()
TASK = default_task()
SIX = load_coefficients(ROOT / "config" / "coefficients_6hz.yaml")
MS = 1_000_000
GENERATOR = "/excitation_generator"


def _commands(seconds: float):
    """The generator's schedule entry and commands over ``seconds``, woken every 10 ms as its node is."""
    player = Player(TASK, MS)
    player.play(SIX)
    batches = [player.due(now) for now in range(10 * MS, int(seconds * NS) + 1, 10 * MS)]
    u = np.concatenate([b.excitation for b in batches if b is not None])
    entry = replace(batches[0].announcements[0], source=GENERATOR)
    return entry, [Command(GENERATOR, k + 1, (float(a), float(b))) for k, (a, b) in enumerate(u)]


def _run(torques=(), seconds=2.0, batch=97):
    """States (n, 6) and stamps of a stepper fed ``batch`` commands per wake-up, with ``torques`` ((N m, stamp ns
    from the motion's start)) applied before any command."""
    entry, commands = _commands(seconds)
    stepper = Stepper(PLANT, TASK, MS)
    stepper.follow(entry)
    for torque, stamp in torques:
        stepper.apply_torque(torque, entry.grid_origin_ns + stamp)
    samples = []
    for k in range(0, len(commands), batch):
        stepper.receive(commands[k:k + batch])
        samples += stepper.step()
    return stepper, np.array([s.stamp_ns for s in samples]) - entry.grid_origin_ns, np.array([s.state for s in samples])


def test_a_zero_torque_and_split_batches_change_nothing_bit_for_bit():
    _, stamps, plain = _run()
    stepper, stamps_zero, zero = _run([(0.0, 0), (0.0, 500 * MS + 123), (0.0, 1500 * MS)])
    np.testing.assert_array_equal(stamps, stamps_zero)
    np.testing.assert_array_equal(plain, zero)  # the batches were split at 0.501 s and 1.5 s
    assert stepper.counts["torques"] == 3 and stepper.torque == 0.0
    assert PLANT.packed[L.EXTERNAL_TORQUE] == 0.0  # the plant's own packed array is never written


@pytest.mark.parametrize("torque", [0.05, -0.02])
def test_a_short_pulse_changes_the_velocity_by_its_impulse_over_the_inertia(torque):
    start, width = 1000 * MS, 1 * MS  # one command interval
    _, stamps, plain = _run()
    stepper, _, pushed = _run([(torque, start), (0.0, start + width)])
    before = np.searchsorted(stamps, start)
    np.testing.assert_array_equal(plain[: before + 1], pushed[: before + 1])  # nothing before the pulse
    after = np.searchsorted(stamps, start + width)
    jump = pushed[after, 1] - plain[after, 1]
    # the tendons act as springs of about 140 rad/s: over 1 ms they take (140 * 1e-3)^2 / 6 = 0.3 % of the impulse
    assert jump == pytest.approx(torque * width * 1e-9 / PLANT.finger.inertia, rel=0.01)
    assert stepper.torque == 0.0


def test_a_torque_holds_from_the_first_interval_at_or_after_its_stamp_until_the_next():
    _, stamps, plain = _run(seconds=0.5)
    # stamped 0.2 ms into an interval: it starts with the next one; the later of two alike stamps wins
    stepper, _, pushed = _run([(0.01, 100 * MS + 200_000), (0.03, 200 * MS), (0.02, 200 * MS)], seconds=0.5)
    first = np.flatnonzero(np.any(pushed != plain, axis=1))[0]
    assert stamps[first] == 102 * MS  # the state at the end of the interval that began at 101 ms
    assert stepper.torque == 0.02
    with pytest.raises(ValueError, match="finite"):
        stepper.apply_torque(float("nan"), 0)
