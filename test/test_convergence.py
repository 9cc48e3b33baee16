"""The fixed-step RK4 converges under step refinement on realistic tapping inputs."""

import itertools
from pathlib import Path

import numpy as np
import pytest

from finger_tap.model import default_plant, load_coefficients
from finger_tap.model.convergence import step_refinement
from finger_tap.optim import default_task

DATA = Path(__file__).parent / "data"
PLANT = default_plant()


def _task_run(exc):
    """(start, t_end, reference) of the task the set was made for."""
    task = default_task().matching(exc)
    return task.start_state(PLANT, exc), task.duration, task.reference()


@pytest.mark.parametrize("frequency", [2, 6])
def test_theta_error_shrinks_with_the_step(frequency):
    exc = load_coefficients(DATA / f"coefficients_{frequency}hz.yaml")
    rows = step_refinement(PLANT, exc, *_task_run(exc))
    errors = [r["theta_error"] for r in rows]
    assert all(b < a for a, b in itertools.pairwise(errors)), errors
    orders = [r["order"] for r in rows[1:]]
    # RK4 drops to about second order at the model's kinks (force-velocity branch, activation switch)
    assert min(orders) > 1.0 and np.mean(orders) > 1.5, orders


def test_default_step_meets_the_accuracy_target_at_2hz():
    exc = load_coefficients(DATA / "coefficients_2hz.yaml")
    rows = step_refinement(PLANT, exc, *_task_run(exc), steps=(PLANT.simulation.time_step,))
    assert rows[0]["theta_error"] < 1e-5
    assert rows[0]["cost_error"] < 1e-6
