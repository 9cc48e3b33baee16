"""0 <= u <= 1: the constraint grid, the 10x finer check and the affine repair."""

import time

import numpy as np
import pytest

from finger_tap.model import Excitation
from finger_tap.optim.feasibility import (
    FINE_FACTOR,
    bound_violation,
    constraint_matrix,
    period_grid,
    repair,
)


def test_constraint_matrix_gives_the_excitations_of_both_muscles():
    rng = np.random.default_rng(1)
    linear = rng.normal(scale=0.2, size=(2, 15))
    G = constraint_matrix(7)
    n = G.shape[0] // 2
    e = Excitation.from_linear(3.0, linear)
    t = np.arange(n) / (n * 3.0)
    np.testing.assert_allclose(G @ linear.ravel(), e.evaluate(t).T.ravel(), atol=1e-12)


def test_repair_makes_any_coefficients_feasible_on_the_fine_grid_and_keeps_feasible_ones():
    rng = np.random.default_rng(2)
    fine = period_grid(7, FINE_FACTOR)
    for _ in range(20):
        linear = rng.normal(scale=0.5, size=(2, 15))
        fixed = repair(linear, 7)
        assert bound_violation(fixed, fine) <= 1e-12
        assert Excitation.from_linear(2.0, fixed).bound_violation() < 1e-4  # 4096 samples, between fine points
    feasible = np.zeros((2, 15))
    feasible[:, 0] = 1.0  # u = 0.5
    feasible[:, 1] = 0.3
    np.testing.assert_array_equal(repair(feasible, 7), feasible)


def test_repair_keeps_the_waveform_shape():
    linear = np.zeros((2, 15))
    linear[:, 0] = 1.0
    linear[:, 1] = 0.9  # u = 0.5 + 0.9 cos: range [-0.4, 1.4]
    fixed = repair(linear, 7)
    np.testing.assert_allclose(fixed[:, 2:], 0.0)
    u = period_grid(7, FINE_FACTOR) @ fixed[0]
    assert u.min() == np.float64(0.0) or abs(u.min()) < 1e-12
    assert abs(u.max() - 1.0) < 1e-12


@pytest.mark.parametrize("scale, lower, seed", [(0.12, 0.0, 3), (0.4, 0.0, 4), (0.4, 0.01, 5), (0.25, 0.01, 6)])
def test_projection_is_the_nearest_feasible_point_on_the_fine_grid(scale, lower, seed):
    """Against an independent QP solver (SLSQP on the same problem, every row) and the affine repair, which is
    farther; excursions a little outside the bounds, and far outside (hundreds of rows past a bound, as after a
    re-plan's SLSQP step overshot)."""
    from scipy.optimize import minimize

    from finger_tap.optim.feasibility import project

    rng = np.random.default_rng(seed)
    check = constraint_matrix(7, FINE_FACTOR)
    linear = np.zeros((2, 15))
    linear[:, 0] = 2 * 0.5
    linear[:, 1:] = rng.normal(scale=scale, size=(2, 14))
    x = linear.ravel()
    assert bound_violation(x, period_grid(7, FINE_FACTOR)) > 1e-3
    metric = np.diag(rng.uniform(0.5, 2.0, size=30))
    p = project(x, metric, check, lower)
    assert np.min(check @ p) >= lower and np.max(check @ p) <= 1.0
    w = np.linalg.solve(metric, p - x)
    ref = minimize(lambda v: v @ v, np.zeros(30), jac=lambda v: 2 * v, method="SLSQP",
                   constraints=[{"type": "ineq", "fun": lambda v: check @ (x + metric @ v) - lower},
                                {"type": "ineq", "fun": lambda v: 1.0 - check @ (x + metric @ v)}],
                   options={"ftol": 1e-14, "maxiter": 500})
    assert ref.success
    assert w @ w == pytest.approx(ref.x @ ref.x, rel=1e-6)
    np.testing.assert_allclose(w, ref.x, atol=1e-5 * np.linalg.norm(ref.x))
    repaired = repair(linear, 7).ravel()
    w_repair = np.linalg.solve(metric, repaired - x)
    assert w @ w < w_repair @ w_repair
    inside = np.zeros(30)
    inside[[0, 15]] = 1.0  # u = 0.5: already feasible, returned as it is
    np.testing.assert_array_equal(project(inside, metric, check, 0.0), inside)


def test_a_projection_out_of_time_gives_up_and_a_feasible_point_needs_none():
    from finger_tap.optim.feasibility import project

    check, metric = constraint_matrix(7, FINE_FACTOR), np.eye(30)
    outside, inside = np.zeros(30), np.zeros(30)
    outside[[0, 1, 15]] = 1.0, 0.8, 1.0  # flexor u = 0.5 + 0.8 cos: past both bounds
    inside[[0, 15]] = 1.0
    past = time.perf_counter() - 1.0
    assert project(outside, metric, check, 0.0, give_up=past) is None
    assert project(outside, metric, check, 0.0) is not None
    np.testing.assert_array_equal(project(inside, metric, check, 0.0, give_up=past), inside)
