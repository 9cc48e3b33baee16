"""The objective: residuals reproduce the simulator's J; gradients agree with central differences."""

import threading

import numpy as np
import pytest

from finger_tap.model import Excitation, Reference, default_plant, simulate
from finger_tap.optim import Cancelled, default_task, optimize
from finger_tap.optim.global_search import shaped
from finger_tap.optim.guess import feedforward_guess
from finger_tap.optim.objective import Objective
from finger_tap.optim.scaling import gauss_newton_scaling


@pytest.fixture(scope="module")
def problem():
    """6 Hz, the feed-forward waveforms lifted by 0.1 so both excitations stay above a_min.

    Where u < a_min the clamp makes J piecewise (a kink when u crosses a_min), and no
    finite difference is a derivative there; above it J is smooth and they must agree.
    """
    plant, task = default_plant(), default_task().replace(frequency=6.0)
    objective = Objective(plant, task)
    linear = feedforward_guess(plant, task).linear
    x = shaped(linear, np.array([0.1, 0.8, 0.0, 0.1, 0.8, 0.0]))[0].ravel()
    u = Excitation.from_linear(6.0, x.reshape(2, -1)).bounds()
    assert u[:, 0].min() > 2 * plant.muscle.minimum_activation and u[:, 1].max() < 1.0
    return objective, x


def test_residuals_sum_of_squares_is_the_simulators_cost(problem):
    objective, x = problem
    r = objective.residuals(x[None])[0]
    J1, J2, J = objective.terms(x)
    assert r.size == 3 * (objective.simulator.grid.n_steps + 1)
    assert float(r @ r) == pytest.approx(float(J[0]), rel=1e-12)
    mu = objective.task.effort_weight
    assert float(J[0]) == pytest.approx(mu * J1[0] + (1 - mu) * J2[0], rel=1e-14)


def _central_gradient(objective: Objective, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central differences of the simulator's J along the coefficient axes, one batch of 60."""
    E = h * np.eye(x.size)
    J = objective.costs(np.vstack([x + E, x - E]))
    return (J[: x.size] - J[x.size :]) / (2.0 * h)


def test_exact_gradient_and_gauss_newton_gradient_match_central_differences(problem):
    objective, x = problem
    J, g = objective.cost_and_gradient(x)
    assert J == pytest.approx(objective.cost(x), rel=1e-12)
    fd = _central_gradient(objective, x)
    assert np.linalg.norm(g - fd) < 1e-6 * np.linalg.norm(fd)
    r, R = objective.residuals_and_jacobian(x)
    assert np.linalg.norm(2.0 * R.T @ r - fd) < 1e-6 * np.linalg.norm(fd)


def test_gradient_from_a_given_state_over_a_horizon_matches_central_differences():
    """A re-plan's objective: from a state on the motion, over one period starting at t0 = 0.3 s."""
    plant, task = default_plant(), default_task().replace(frequency=6.0)
    linear = feedforward_guess(plant, task).linear
    x = shaped(linear, np.array([0.1, 0.8, 0.0, 0.1, 0.8, 0.0]))[0].ravel()
    start = task.simulate(plant, Excitation.from_linear(6.0, x.reshape(2, -1)), t_end=0.3).state(-1)
    objective = Objective(plant, task, start=start, start_time=0.3, t_end=task.period)
    J, g = objective.cost_and_gradient(x)
    fd = _central_gradient(objective, x)
    assert np.linalg.norm(g - fd) < 1e-6 * np.linalg.norm(fd)
    # the horizon's J is the plain simulator's: the excitation advanced by t0 (a delay of -t0 f periods
    # rotates harmonic n by -2 pi n f t0), scored against theta_d(t0 + t)
    advanced = shaped(x.reshape(2, -1), np.array([0.0, 1.0, -0.3 * 6.0, 0.0, 1.0, -0.3 * 6.0]))[0]
    reference = Reference(lambda t: task.desired_angle(0.3 + t), task.amplitude)
    run = simulate(plant, Excitation.from_linear(6.0, advanced), start, task.period, reference=reference)
    assert J == pytest.approx(task.cost(run.effort, run.tracking), rel=1e-12)
    assert objective.cost(x) == pytest.approx(J, rel=1e-12)


def test_scaling_is_an_exact_change_of_variables(problem):
    objective, x = problem
    scaling = gauss_newton_scaling(objective, x)
    z = np.random.default_rng(0).normal(size=x.size)
    np.testing.assert_allclose(scaling.to_z(scaling.to_x(z)), z, atol=1e-6 * np.abs(z).max())


def test_shape_family_identity_and_delay():
    linear = feedforward_guess(default_plant(), default_task()).linear
    same = shaped(linear, np.array([0.0, 1.0, 0.0, 0.0, 1.0, 0.0]))[0]
    np.testing.assert_allclose(same, linear, atol=1e-15)
    from finger_tap.model.excitation import fourier_basis

    t = np.linspace(0.0, 1.0, 50, endpoint=False)
    moved = shaped(linear, np.array([0.05, 0.8, 0.1, 0.0, 1.0, 0.0]))[0]
    u = fourier_basis(1.0, t, 7) @ linear[0]
    u_moved = fourier_basis(1.0, t + 0.1, 7) @ moved[0]  # delayed by 0.1 period
    np.testing.assert_allclose(u_moved, u.mean() + 0.05 + 0.8 * (u - u.mean()), atol=1e-12)


def test_cancel_raises_cancelled():
    cancel = threading.Event()
    cancel.set()
    with pytest.raises(Cancelled):
        optimize(default_plant(), default_task().replace(frequency=4.0), cancel=cancel)
