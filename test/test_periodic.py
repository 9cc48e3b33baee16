"""Steady cycles, their Floquet multipliers and the periodic optimum, against the simulator itself.

The independent facts: a long open-loop run of the simulator settles on the cycle Newton finds;
the monodromy matrix from the tangent pass equals central differences of ``simulate`` over one
period; a perturbation of the cycle shrinks per period by the largest |multiplier|; the
multipliers converge under step refinement; the periodic optimum, played from its start state,
repeats every period with the cost it reports.
"""

import math
from pathlib import Path

import numpy as np
import pytest

from finger_tap.model import State, default_plant, load_coefficients, save_coefficients, simulate
from finger_tap.model.excitation import read_coefficient_file
from finger_tap.optim import default_task
from finger_tap.optim.case_metrics import case_record, recorded_solution
from finger_tap.optim.cycle import PeriodMap, state_scale
from finger_tap.optim.feasibility import FINE_FACTOR, bound_violation, period_grid
from finger_tap.optim.floquet import perturbation_decay, stability
from finger_tap.optim.periodic import PeriodicObjective, PeriodicSettings, optimize_periodic
from finger_tap.optim.records import StudyResults
from finger_tap.optim.tracking import rms_per_window

CONFIG = Path(__file__).resolve().parents[1] / "config"
PLANT = default_plant()
EXCITATION = load_coefficients(CONFIG / "coefficients_6hz.yaml")
TASK = default_task().matching(EXCITATION)


@pytest.fixture(scope="module")
def cycle_6hz():
    """The steady cycle of the 6 Hz transient optimum, from its state after three cycles."""
    settled = TASK.simulate(PLANT, EXCITATION, t_end=3 * TASK.period).state(-1).array
    return PeriodMap(PLANT, TASK).cycle(EXCITATION.linear, settled)


def test_the_open_loop_run_settles_on_the_cycle_newton_finds(cycle_6hz):
    assert cycle_6hz.error <= 1e-10
    one = simulate(PLANT, EXCITATION, State(cycle_6hz.start), TASK.period)  # the simulator's own period
    assert np.max(np.abs(one.state(-1).array - cycle_6hz.start) / state_scale(PLANT, TASK)) < 1e-9
    # 360 periods of play from the task's start, on the period map's own step (whole periods, as dt_out = T
    # gives): the motion ends on the cycle, to what 360 periods of a 0.975 multiplier leave of the start's offset
    scale = state_scale(PLANT, TASK)
    run = simulate(PLANT, EXCITATION, TASK.start_state(PLANT, EXCITATION), 360 * TASK.period, TASK.period)
    offsets = np.max(np.abs(np.column_stack([run.theta, run.omega, run.activation, run.fiber_length])
                            - cycle_6hz.start) / scale, axis=1)
    assert offsets[-1] < 1e-3 * offsets[3] and offsets[-1] < 1e-4
    # the measurement (60 s on the 0.5 ms step, RMS per 1 s window): 3.87 deg from 30 s on
    steady = TASK.simulate(PLANT, EXCITATION, start=State(cycle_6hz.start), t_end=TASK.period)
    assert math.degrees(TASK.amplitude * math.sqrt(steady.tracking)) == pytest.approx(3.87, abs=0.02)


def test_the_cycle_carries_the_pass_from_its_start_and_its_coefficient_jacobian(cycle_6hz):
    """J of a cycle comes from the Newton solve's last recording pass and dx(T)/dc from a tangent pass over it:
    both what a pass of their own from x* gives, to the last bit."""
    period_map = PeriodMap(PLANT, TASK)
    own = period_map.derivatives.end_state_jacobian(EXCITATION.linear, cycle_6hz.start)
    assert cycle_6hz.run.complete and cycle_6hz.run.cost == own.run.cost
    assert np.array_equal(cycle_6hz.run.states, own.run.states)
    assert np.array_equal(cycle_6hz.monodromy, own.d_start)
    assert np.array_equal(cycle_6hz.d_coefficients, own.d_coefficients)


def test_monodromy_matches_central_differences_of_the_simulator(cycle_6hz):
    scale = state_scale(PLANT, TASK)
    fd = np.empty((6, 6))
    for j in range(6):
        h = 1e-6 * scale[j]
        ends = [simulate(PLANT, EXCITATION, State(cycle_6hz.start + sign * h * np.eye(6)[j]), TASK.period)
                .state(-1).array for sign in (1.0, -1.0)]
        fd[:, j] = (ends[0] - ends[1]) / (2 * h)
    # compare in scaled coordinates (the entries span 1e-3 to 1e3 in SI)
    exact = cycle_6hz.monodromy * scale[None, :] / scale[:, None]
    assert np.max(np.abs(fd * scale[None, :] / scale[:, None] - exact)) < 1e-5 * np.max(np.abs(exact))
    fd_largest = np.max(np.abs(np.linalg.eigvals(fd)))
    assert stability(cycle_6hz, TASK.period).largest == pytest.approx(fd_largest, rel=1e-6)


def test_a_perturbation_shrinks_by_the_largest_multiplier_per_period(cycle_6hz):
    s = stability(cycle_6hz, TASK.period)
    assert 0.9 < s.largest < 1.0 and s.stable  # slow: the drift of the transient optimum over tens of seconds
    assert s.recovery_time == pytest.approx(TASK.period / -math.log(s.largest))
    # the linearization's prediction: approached as the perturbation shrinks (the decay of a large one is not
    # linear: 0.9696 for 0.5 rad/s, 0.02 activation and 0.1 mm of fibre)
    for perturbation in (np.array([0, 0.5, 0.02, 0, 0, 1e-4]), np.array([0, 0, 0, 0.05, 0, 0])):
        errors = [abs(perturbation_decay(PLANT, TASK, EXCITATION, State(cycle_6hz.start), k * perturbation, 60, skip=10)
                      - s.largest) for k in (1.0, 0.1, 0.01)]
        assert errors[0] > errors[1] > errors[2] and errors[2] < 1e-4 * s.largest


def test_multipliers_converge_under_step_refinement(cycle_6hz):
    largest = []
    for step in (5e-4, 2.5e-4, 1.25e-4):
        plant = PLANT.replace(**{"simulation.time_step": step})
        found = PeriodMap(plant, TASK).cycle(EXCITATION.linear, cycle_6hz.start)
        largest.append(stability(found, TASK.period).largest)
    differences = np.abs(np.diff(largest))
    # first order (the model's branch switches, a_min clamp and activation law, are met between steps): the
    # accuracy docs/STEADY_STATE.md states, about 1e-4 at the default step
    assert differences[1] < 0.7 * differences[0] and differences[0] < 2e-4
    assert largest[0] == pytest.approx(stability(cycle_6hz, TASK.period).largest, rel=1e-12)


def test_the_steady_cycle_gradient_is_exact(cycle_6hz):
    objective = PeriodicObjective(PLANT, TASK, cycle_6hz.start)
    x = EXCITATION.linear.ravel()
    J, g = objective.cost_and_gradient(x)
    rng = np.random.default_rng(0)
    for _ in range(3):
        d = rng.standard_normal(x.size)
        d /= np.linalg.norm(d)
        h = 1e-6
        fd = (objective.cost(x + h * d) - objective.cost(x - h * d)) / (2 * h)
        assert g @ d == pytest.approx(fd, rel=1e-5)
    r, R = objective.residuals_and_jacobian(x)
    assert r @ r == pytest.approx(J, rel=1e-8)
    fd = (objective.residuals_and_jacobian(x + h * d)[0] - objective.residuals_and_jacobian(x - h * d)[0]) / (2 * h)
    assert np.linalg.norm(fd - R @ d) < 1e-5 * np.linalg.norm(fd)


@pytest.fixture(scope="module")
def periodic_6hz():
    return optimize_periodic(PLANT, TASK, settings=PeriodicSettings.quick())


def test_the_periodic_optimum_repeats_with_the_cost_it_reports(periodic_6hz, tmp_path):
    s = periodic_6hz
    assert s.periodicity_error <= 1e-9
    assert bound_violation(s.excitation.linear, period_grid(7, FINE_FACTOR)) == 0.0 == s.constraint_violation
    # played from its start for 20 periods on the one-period grid's step: every period costs the same
    run = simulate(PLANT, s.excitation, s.start, 20 * TASK.period, TASK.period, TASK.reference())
    assert TASK.cost(run.effort, run.tracking) == pytest.approx(s.J, rel=1e-6)
    steady = TASK.simulate(PLANT, s.excitation, start=s.start, t_end=TASK.period)
    assert TASK.cost(steady.effort, steady.tracking) == pytest.approx(s.J, rel=1e-9)
    # lower than the transient optimum's own steady cycle, from which it started
    transient = s.transient.excitation
    settled = TASK.simulate(PLANT, transient, t_end=3 * TASK.period).state(-1).array
    own = PeriodicObjective(PLANT, TASK, settled).cost(transient.linear.ravel())
    assert s.J < own
    assert s.stability.largest == pytest.approx(s.metrics()["largest_multiplier"])
    # the file keeps the start: a round trip
    path = tmp_path / "p.yaml"
    save_coefficients(path, s.excitation, s.metrics(), start=s.start)
    excitation, start = read_coefficient_file(path, 7)
    np.testing.assert_allclose(start.array, s.start.array, rtol=1e-15)
    np.testing.assert_allclose(excitation.linear, s.excitation.linear, rtol=1e-12, atol=1e-15)


def test_a_transient_solve_already_run_gives_the_same_periodic_optimum_through_study_json(periodic_6hz, tmp_path):
    """The study's steady part starts from the sweep case's record instead of solving it again: the same starts,
    read back from study.json, give the same optimum bit for bit, without the transient solve."""
    results = StudyResults({})
    record = case_record(PLANT, TASK, periodic_6hz.transient, mass_scale=1.0, specific_tension=50.0)
    results.add("sweep", record)
    results.write(tmp_path / "study.json")
    transient = recorded_solution(StudyResults.read(tmp_path / "study.json").cases["sweep"][0])
    again = optimize_periodic(PLANT, TASK, settings=PeriodicSettings.quick(), transient=transient)
    assert again.J == periodic_6hz.J and again.transient is transient
    np.testing.assert_array_equal(again.excitation.linear, periodic_6hz.excitation.linear)
    np.testing.assert_array_equal(again.start.array, periodic_6hz.start.array)
    assert again.simulations == periodic_6hz.simulations - periodic_6hz.transient.simulations
    # a continuation joins the recorded starts: from the optimum itself, nothing worse than it
    joined = optimize_periodic(PLANT, TASK, settings=PeriodicSettings.quick(), transient=transient,
                               initial=periodic_6hz.excitation)
    assert joined.starts == periodic_6hz.starts + 1 and joined.J <= periodic_6hz.J * (1 + 1e-12)


def test_rms_per_window_of_a_sinusoid():
    t = np.arange(0, 3.0 + 1e-12, 1e-3)
    starts, rms = rms_per_window(t, 0.2 * np.sin(2 * math.pi * 5 * t) * (1 + (t >= 2)), 1.0)
    np.testing.assert_allclose(starts, [0.0, 1.0, 2.0])
    np.testing.assert_allclose(rms, [0.2 / math.sqrt(2)] * 2 + [0.4 / math.sqrt(2)], rtol=1e-9)
    with pytest.raises(ValueError, match="window"):
        rms_per_window(t, t, 0.0)
