"""0 <= u <= 1: the constraint grid, the 10x finer check and the affine repair."""

import numpy as np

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
