"""The optimizer's live cost over the last cycles, and its fixed-size sample histories (no ROS)."""

import numpy as np
import pytest

from finger_tap.loop.live_cost import LiveCost, StreamHistory
from finger_tap.optim import default_task

TASK = default_task().replace(frequency=5.0)
A = TASK.amplitude
NS = 1_000_000_000


def _feed(cost: LiveCost, t: np.ndarray, offset: np.ndarray, effort: np.ndarray) -> None:
    theta_d = A * np.sin(2 * np.pi * 5.0 * t)
    for ti, th, e, off in zip(t, theta_d, effort, offset, strict=True):
        stamp = round(ti * NS)
        cost.joint.append(stamp, th + off)
        cost.desired.append(stamp, th)
        cost.activation_square.append(e)


def test_history_keeps_the_newest_rows_in_order():
    history = StreamHistory(5, 2)
    for k in range(23):
        history.append(k, -k)
    assert len(history) == 5
    np.testing.assert_array_equal(history.rows, [[k, -k] for k in range(18, 23)])


def test_cost_is_none_until_the_window_is_covered():
    cost = LiveCost()
    t = np.arange(0, 0.5, 1e-3)  # 2.5 cycles at 5 Hz: the 3-cycle window is not covered yet
    _feed(cost, t, np.zeros(t.size), np.full(t.size, 0.1))
    assert cost.cost(TASK, 3) is None


def test_cost_covers_only_the_last_cycles():
    """A constant tracking offset c gives J2 = (c / A)^2; an earlier, larger offset is outside the window."""
    cost = LiveCost(capacity=5000)
    t = np.arange(0, 2.0, 1e-3)
    late = t >= 1.2  # the last 0.8 s: 4 cycles at 5 Hz
    offset = np.where(late, 0.01, 0.2)
    effort = np.where(late, 0.05, 0.9)
    _feed(cost, t, offset, effort)
    j1, j2, j = cost.cost(TASK, 3)
    assert j1 == pytest.approx(0.05) and j2 == pytest.approx((0.01 / A) ** 2)
    mu = TASK.effort_weight
    assert j == pytest.approx(mu * j1 + (1 - mu) * j2)


def test_theta_is_interpolated_at_the_desired_stamps():
    """joint_states at 1 kHz, desired at 100 Hz on a shifted grid: a linear ramp is interpolated exactly."""
    cost = LiveCost()
    for k in range(2000):
        cost.joint.append(k * 1_000_000, 1e-3 * k)  # theta = t (rad per s)
        cost.activation_square.append(0.0)
    for k in range(199):
        stamp = k * 10_000_000 + 500_000
        cost.desired.append(stamp, stamp * 1e-9 - A * 0.1)  # theta - theta_d = 0.1 A everywhere
    assert cost.cost(TASK, 3)[1] == pytest.approx(0.01)
