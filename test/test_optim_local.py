"""The local stage's line search: trials cut off once they are bound to be rejected leave SLSQP's path as it was."""

import numpy as np
import pytest

from finger_tap.model import default_plant
from finger_tap.optim import default_task
from finger_tap.optim.feasibility import FINE_FACTOR, constraint_matrix, repair
from finger_tap.optim.guess import feedforward_guess
from finger_tap.optim.local import LocalSearch, _LineSearch
from finger_tap.optim.objective import Objective


def _local_search(frequency: float) -> tuple[LocalSearch, list[bool]]:
    """Two rounds of the local stage from the feed-forward guess; and, per recording pass, whether it ran to the end."""
    plant, task = default_plant(), default_task().replace(frequency=frequency)
    order = task.fourier_order
    objective = Objective(plant, task)
    complete: list[bool] = []
    recorded_cost = objective.recorded_cost

    def counted(x, cutoff=np.inf):
        J, run = recorded_cost(x, cutoff)
        complete.append(run.complete)
        return J, run

    objective.recorded_cost = counted
    x0 = repair(feedforward_guess(plant, task).linear, order).ravel()
    search = LocalSearch(objective, x0, constraint_matrix(order), constraint_matrix(order, FINE_FACTOR),
                         iterations=40, rounds=2, tolerance=1e-3)
    while not search.done:
        search.round()
    return search, complete


@pytest.mark.parametrize("frequency", [2.0, 6.0])
def test_cut_off_trials_leave_the_path_and_the_optimum_bit_for_bit(frequency, monkeypatch):
    """Trials above J0 + 4 |h3| are rejected with the step cut by ten whatever their J (Kraft's line search):
    stopping their passes there gives the same evaluations, iterates and optimum as simulating every trial to
    the end (LAST_CUT_TRIAL = 0), and some passes were in fact stopped."""
    cut, cut_passes = _local_search(frequency)
    monkeypatch.setattr(_LineSearch, "LAST_CUT_TRIAL", 0)
    full, full_passes = _local_search(frequency)
    assert all(full_passes) and not all(cut_passes)
    assert len(cut_passes) == len(full_passes)
    assert cut.best_J == full.best_J and np.array_equal(cut.best_x, full.best_x)
    assert cut.sqp_iterations == full.sqp_iterations
