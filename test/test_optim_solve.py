"""optimize(): tracking at 2 Hz, the bound on the fine grid, reproducibility, the metrics contract."""

import math

import numpy as np
import pytest

from finger_tap.model import default_plant
from finger_tap.optim import Solution, SolveSettings, default_task, optimize
from finger_tap.optim.case_metrics import case_record

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def two_hz():
    plant, task = default_plant(), default_task().replace(frequency=2.0)
    lines: list[str] = []
    return (plant, task), optimize(plant, task, progress=lines.append), lines


def test_2hz_tracks_within_half_a_degree_with_the_extensor_doing_the_work(two_hz):
    (plant, task), solution, _ = two_hz
    record = case_record(plant, task, solution, mass_scale=1.0, specific_tension=50.0)
    assert record.rms_error_deg < 0.5
    trajectory = task.simulate(plant, solution.excitation)
    rms = math.degrees(float(np.sqrt(np.mean((trajectory.theta - trajectory.theta_desired) ** 2))))
    assert rms < 0.5
    # gravity flexes the finger: the extensor holds and moves it, the flexor is nearly silent
    assert record.mean_a_extensor > 3.0 * record.mean_a_flexor
    assert record.max_u_flexor < 0.05 < record.max_u_extensor


def test_excitations_respect_the_bound_on_a_fine_grid(two_hz):
    _, solution, _ = two_hz
    assert solution.excitation.bound_violation(samples=20000) <= 1e-6  # 20000 samples, not the repair's own 1500
    solution.excitation.validated(order=7)


def test_solution_contract(two_hz):
    (plant, task), solution, lines = two_hz
    assert isinstance(solution, Solution)
    e = solution.excitation
    assert e.frequency == 2.0 and e.amplitude == task.amplitude and e.flexor.size == 15
    run = task.simulate(plant, e)
    assert solution.J == pytest.approx(task.cost(run.effort, run.tracking), rel=1e-9)
    assert solution.J == pytest.approx(0.1 * solution.J1 + 0.9 * solution.J2, rel=1e-12)
    assert solution.starts == len(solution.start_costs) >= 2
    assert solution.J == pytest.approx(min(solution.start_costs), rel=1e-12)  # the best start is the optimum
    metrics = solution.metrics()
    assert {"J", "J1", "J2", "starts", "J_spread", "constraint_violation", "solve_seconds"} <= set(metrics)
    assert all(type(v) in (int, float) for v in metrics.values())
    assert any("global stage" in line for line in lines) and lines[-1].startswith("2 Hz: J =")


def test_same_seed_same_optimum_and_continuation_is_used():
    problem = default_plant(), default_task().replace(frequency=4.0)
    first = optimize(*problem, settings=SolveSettings.quick())
    again = optimize(*problem, settings=SolveSettings.quick())
    assert again.J == first.J
    np.testing.assert_array_equal(again.excitation.extensor, first.excitation.extensor)
    # a budget too small to find that optimum alone ends at or below it when continued from it
    tiny = SolveSettings(starts=1, global_evaluations=14, sqp_iterations=3, sqp_rounds=1)
    alone = optimize(*problem, settings=tiny)
    continued = optimize(*problem, settings=tiny, initial=first.excitation)
    run = problem[1].simulate(problem[0], first.excitation)
    assert continued.J <= problem[1].cost(run.effort, run.tracking) * (1 + 1e-9) < alone.J, (continued.J, alone.J)


def test_a_larger_budget_contains_the_default_run_and_never_ends_higher():
    """scaled(k) repeats this run's CMA-ES generations, starts and schedule first, then searches more."""
    problem = default_plant(), default_task().replace(frequency=4.0)
    small = SolveSettings(starts=2, global_evaluations=60, sqp_iterations=8, sqp_rounds=2)
    base = optimize(*problem, settings=small)
    big = optimize(*problem, settings=small.scaled(2))
    assert big.starts == 2 * base.starts
    # the base run's starts come first and continue its path: each ends no higher than it did there
    for here, there in zip(big.start_costs, base.start_costs, strict=False):
        assert here <= there * (1 + 1e-12)
    assert big.J <= base.J * (1 + 1e-12)
    assert big.simulations > base.simulations
    with pytest.raises(ValueError):
        small.scaled(2).scaled(2)
