"""The objective: residuals reproduce the simulator's J; gradients agree with central differences."""

import threading

import numpy as np
import pytest

from finger_tap.model import Excitation, default_plant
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


def test_gauss_newton_gradient_matches_central_differences(problem):
    objective, x = problem
    r, R = objective.residuals_and_jacobian(x)
    _, g = objective.cost_and_gradient(x, central=True)
    assert np.linalg.norm(2.0 * R.T @ r - g) < 1e-5 * np.linalg.norm(g)


def test_scaled_forward_gradient_matches_central_differences(problem):
    """The local stage's gradient: forward differences along the scaled directions, vs central ones in x."""
    objective, x = problem
    scaling = gauss_newton_scaling(objective, x)
    J, g_z = objective.cost_and_directional_gradient(x, scaling.matrix)
    _, g_x = objective.cost_and_gradient(x, central=True)
    assert J == pytest.approx(objective.cost(x), rel=1e-15)
    # 0.2 % measured: truncation along the flattest Gauss-Newton directions, where the true curvature is larger
    assert np.linalg.norm(g_z - scaling.matrix.T @ g_x) < 5e-3 * np.linalg.norm(g_z)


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
