"""replan(): from a perturbed state on the 6 Hz motion, the best feasible plan is never worse than the
previous excitation and is scored exactly as the plain simulator scores that span of the motion."""

from pathlib import Path

import numpy as np
import pytest

from finger_tap.errors import InputError
from finger_tap.model import Excitation, Reference, State, default_plant, load_coefficients, simulate
from finger_tap.model.excitation import BOUND_TOLERANCE
from finger_tap.optim import default_task
from finger_tap.optim.global_search import shaped
from finger_tap.optim.replan import Plan, ReplanSettings, replan

pytestmark = pytest.mark.slow
CONFIG = Path(__file__).resolve().parents[1] / "config"
T0 = 0.31  #: s, a phase of the second period of the 6 Hz motion


@pytest.fixture(scope="module")
def problem():
    plant = default_plant()
    previous = load_coefficients(CONFIG / "coefficients_6hz.yaml")
    task = default_task().matching(previous)
    on_motion = task.simulate(plant, previous, t_end=T0).state(-1).array
    start = State(on_motion + np.array([0.03, -0.5, 0.0, 0.0, 0.0, 0.0]))  # pushed: 1.7 deg, 0.5 rad/s
    return plant, task, previous, start


def _simulated_cost(plant, task, excitation: Excitation, start: State, t0: float, horizon: float) -> float:
    """J over [t0, t0 + horizon] by the plain simulator: the excitation advanced by t0 (a delay of -t0 f
    periods), scored against theta_d(t0 + t)."""
    delay = -t0 * task.frequency
    advanced = shaped(excitation.linear, np.array([0.0, 1.0, delay, 0.0, 1.0, delay]))[0]
    run = simulate(plant, Excitation.from_linear(task.frequency, advanced), start, horizon,
                   reference=Reference(lambda t: task.desired_angle(t0 + t), task.amplitude))
    return float(task.cost(run.effort, run.tracking))


def test_a_generous_deadline_improves_on_the_previous_plan_and_is_reproducible(problem):
    plant, task, previous, start = problem
    plan = replan(plant, task, previous, start, 30.0, start_time=T0)
    assert isinstance(plan, Plan) and plan.converged
    assert plan.J < 0.9 * plan.previous_cost  # measured 0.0120 -> 0.0100 (doc: "Re-planning")
    assert plan.previous_cost == pytest.approx(_simulated_cost(plant, task, previous, start, T0, task.period),
                                               rel=1e-12)
    assert plan.J == pytest.approx(_simulated_cost(plant, task, plan.excitation, start, T0, task.period), rel=1e-12)
    assert plan.J == pytest.approx(task.cost(plan.J1, plan.J2), rel=1e-12)
    assert plan.excitation.bound_violation(samples=20000) <= 1e-6
    assert plan.horizon == pytest.approx(task.period) and plan.start_time == T0
    again = replan(plant, task, previous, start, 30.0, start_time=T0)
    np.testing.assert_array_equal(again.excitation.linear, plan.excitation.linear)


def test_any_deadline_returns_a_feasible_plan_no_worse_than_the_previous(problem):
    plant, task, previous, start = problem
    for deadline in (1e-4, 0.01, 0.05):  # from "no time for a round" up
        plan = replan(plant, task, previous, start, deadline, start_time=T0,
                      settings=ReplanSettings(iterations=10))
        assert plan.J <= plan.previous_cost
        # 20000 samples, not the repair's own 1500 (which reports 0 where the previous set passes the bound by 1.7e-6)
        assert plan.excitation.bound_violation(samples=20000) <= BOUND_TOLERANCE


def test_a_new_frequency_reuses_the_shape_and_longer_horizons(problem):
    plant, task, previous, start = problem
    faster = task.replace(frequency=6.5)
    plan = replan(plant, faster, previous, start, 30.0, start_time=T0, horizon=2 * faster.period)
    assert plan.excitation.frequency == 6.5 and plan.J <= plan.previous_cost
    assert plan.J == pytest.approx(_simulated_cost(plant, faster, plan.excitation, start, T0, 2 * faster.period),
                                   rel=1e-12)


def test_bad_inputs_are_input_errors(problem):
    plant, task, previous, start = problem
    with pytest.raises(InputError):
        replan(plant, task.replace(fourier_order=5), previous, start, 0.05)
    with pytest.raises(InputError):
        replan(plant, task, previous, start, 0.0)
    with pytest.raises(InputError):
        replan(plant, task, previous, State(np.full(6, np.nan)), 0.05)


def test_a_plan_is_kept_only_if_it_costs_less_than_the_previous_set_over_the_judged_horizon(problem):
    """Judged over 3 periods by the plain simulator; over its own horizon a plan is never worse, so it is sent."""
    plant, task, previous, start = problem
    T = task.period
    judged = replan(plant, task, previous, start, 5.0, start_time=T0, judge_horizon=3 * T)
    J_plan = _simulated_cost(plant, task, judged.excitation if not judged.kept_previous else Excitation.from_linear(
        task.frequency, replan(plant, task, previous, start, 5.0, start_time=T0).excitation.linear), start, T0, 3 * T)
    J_previous = _simulated_cost(plant, task, previous, start, T0, 3 * T)
    assert judged.judged == pytest.approx((J_plan, J_previous), rel=1e-9)
    assert judged.kept_previous == (not J_plan < J_previous)
    if judged.kept_previous:
        assert judged.excitation is previous
    own = replan(plant, task, previous, start, 5.0, start_time=T0, judge_horizon=T)
    assert not own.kept_previous and own.judged == pytest.approx((own.J, own.previous_cost), rel=1e-9)
