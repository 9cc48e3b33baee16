"""Exact derivatives of the discrete simulation against central differences of the real simulator.

Agreement is measured as max |exact - fd| / max |exact| over the components. The discrete J is
piecewise smooth: a branch of the model (the activation law's u >= a switch, the a_min clamp,
the force-velocity branches, the substep count) switches at a stage when a coordinate moves
by a little, and a central difference straddling such a switch is no derivative. Where that
happens below (the 2 Hz optimum's flexor, the default start), the test says so and checks the
branch the code takes.
"""

import math
from pathlib import Path

import numpy as np
import pytest

from finger_tap.model import TimeGrid, default_plant, load_coefficients
from finger_tap.model import layout as L
from finger_tap.model.dynamics import _quadratic, derivatives, derivatives_with_partials, quadratic_weights
from finger_tap.model.excitation import fourier_basis
from finger_tap.model.muscle import (
    _fiber_forces,
    activation_rate,
    activation_rate_partials,
    active_force_length,
    active_force_length_slope,
    clamp_activation,
    clamp_activation_slope,
    contraction,
    contraction_with_partials,
    fiber_velocity,
    fiber_velocity_partials,
    musculotendon_length,
    static_fiber_length,
    static_fiber_length_slope,
)
from finger_tap.model.sensitivity import _record, _tangent, start_sensitivity
from finger_tap.model.simulation import _integrate
from finger_tap.model.state import _static_start
from finger_tap.optim import BatchSimulator, default_task
from finger_tap.optim.derivatives import TaskDerivatives
from finger_tap.optim.objective import Objective

CONFIG = Path(__file__).resolve().parents[1] / "config"
P = default_plant()
PACKED = P.packed
A_MIN = P.muscle.minimum_activation
AF, FLEN = P.muscle.force_velocity_shape, P.muscle.max_lengthening_force
#: Typical sizes of the state entries (rad, rad/s, -, -, m, m): steps and error scales per entry.
STATE_SCALE = np.array([1.0, 10.0, 1.0, 1.0, 1e-3, 1e-3])


def _relative(exact: np.ndarray, approx: np.ndarray) -> float:
    return float(np.abs(exact - approx).max() / np.abs(exact).max())


def _central(fn, x: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """Central differences of fn (scalar or array valued) along each coordinate of x; columns = coordinates."""
    cols = []
    for i, h in enumerate(steps):
        e = np.zeros_like(x)
        e[i] = h
        cols.append((np.asarray(fn(x + e)) - np.asarray(fn(x - e))) / (2 * h))
    return np.stack(cols, axis=-1)


def _desired_angle(t: np.ndarray, amplitude: float, frequency: float) -> np.ndarray:
    return default_task().replace(frequency=frequency, amplitude=amplitude).desired_angle(t)


class Setup:
    """The simulator of one task frequency and the derivatives on its grid."""

    def __init__(self, frequency: float):
        self.task = default_task().replace(frequency=frequency)
        self.sim = BatchSimulator(P, self.task)
        self.derivatives = TaskDerivatives.of(P, self.task)

    def fd_cost_gradients(self, linear: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
        """Central differences of the simulator's J1, J2 in the 30 coefficients, one batch of 60."""
        x = linear.ravel()
        E = h * np.eye(x.size)
        j1, j2, _ = self.sim.costs(np.vstack([x + E, x - E]))
        n = x.size
        return (j1[:n] - j1[n:]) / (2 * h), (j2[:n] - j2[n:]) / (2 * h)

    def cost_from(self, linear: np.ndarray, x0: np.ndarray) -> float:
        """The simulator's J from an explicit start x0."""
        u = np.ascontiguousarray(self.sim.basis @ linear.reshape(2, -1).T)
        j1, j2 = _integrate(PACKED, u, self.sim.grid.step, x0, self.sim.theta_d, self.task.amplitude,
                            np.empty((0, 6)), 1)
        return self.task.cost(j1, j2)


@pytest.fixture(scope="module")
def task2():
    return Setup(2.0)


@pytest.fixture(scope="module")
def task6():
    return Setup(6.0)


def _random_feasible(rng: np.random.Generator, order: int = 7) -> np.ndarray:
    """Linear-form coefficients (2, 2K+1) with a_min < u < 1 everywhere: mean in [0.1, 0.5], harmonics
    summing to less than 0.8 (mean - a_min) in amplitude (so no clamp is ever reached)."""
    out = np.empty((2, 2 * order + 1))
    for m in range(2):
        mean = rng.uniform(0.1, 0.5)
        amp = rng.dirichlet(np.ones(order)) * 0.8 * (mean - A_MIN) * rng.uniform(0.3, 1.0)
        phase = rng.uniform(-math.pi, math.pi, order)
        out[m] = np.concatenate([[2 * mean], amp * np.cos(phase), -amp * np.sin(phase)])
    return out


def _rising(td: TaskDerivatives, linear: np.ndarray) -> np.ndarray:
    """Per RK4 stage and muscle, whether the activation law took its rising branch (u > a).

    The recorded d rate / d u is 1/tau: 1/(t1 a_hat) rising, a_hat/t2 falling (a_hat = 0.5 + 1.5 a),
    on either side of 1/sqrt(t1 t2) while a_hat^2 < t2/t1, i.e. a < 0.887 (checked).
    """
    u = np.ascontiguousarray(td.basis @ linear.reshape(2, -1).T)
    x0, _ = td.start(linear)
    states = np.empty((td.n_steps + 1, 6))
    partials = _record(PACKED, u, td.step, x0, td.theta_d, td.amplitude, states, td.effort_weight, math.inf)[2]
    t1, t2 = P.muscle.activation_time_constant, P.muscle.deactivation_time_constant
    assert states[:, 2:4].max() < 0.88
    return partials[:, [4, 6]] > 1.0 / math.sqrt(t1 * t2)


# --- forward values are the simulator's -------------------------------------------------------------------


@pytest.mark.parametrize("frequency, path", [(2.0, "example_coefficients.yaml"), (6.0, "coefficients_6hz.yaml")])
def test_forward_values_are_the_simulators(frequency, path):
    t = Setup(frequency)
    linear = load_coefficients(CONFIG / path).linear
    g = t.derivatives.cost_gradient(linear)
    j1, j2, j = t.sim.costs(linear[None])
    assert g.effort == pytest.approx(j1[0], rel=1e-12)
    assert g.tracking == pytest.approx(j2[0], rel=1e-12)
    assert g.cost == pytest.approx(j[0], rel=1e-12)
    r, _ = t.derivatives.residual_jacobian(linear)
    np.testing.assert_allclose(r, Objective(P, t.task).residuals(linear.ravel()[None])[0], rtol=1e-12, atol=1e-15)
    x0 = t.task.start_state(P, load_coefficients(CONFIG / path)).array
    end = t.derivatives.end_state_jacobian(linear, x0).state
    # states on their own scale: theta(T) ~ 4e-4 rad is near a zero crossing (u rounds differently here,
    # matmul, than in BatchSimulator.states, einsum: 8e-15 rad measured)
    np.testing.assert_allclose(end / STATE_SCALE, t.sim.states(linear[None])[0, -1] / STATE_SCALE, rtol=1e-12,
                               atol=1e-12)


@pytest.mark.parametrize("stiff", [False, True])
def test_recording_pass_is_the_simulator_bit_for_bit(stiff):
    """Same excitation samples, same arithmetic: states and costs identical to _integrate's; the 6 Hz optimum
    from its default start, or 50 ms in 5 ms steps from a stiff start (substeps)."""
    linear = load_coefficients(CONFIG / "coefficients_6hz.yaml").linear
    grid = TimeGrid.make(0.05, 5e-3) if stiff else TimeGrid.make(0.5, P.simulation.time_step)
    u = np.ascontiguousarray(fourier_basis(6.0, grid.stage_times, 7) @ linear.T)
    theta_d = _desired_angle(grid.stage_times[::2], 0.31, 6.0)
    stiff_start = np.array([0.0, 0.0, 0.5, 0.5, 0.25, 0.1])  # slack extensor tendon, stretched flexor fibre
    x0 = stiff_start if stiff else _static_start(PACKED, 0.0, 2 * math.pi * 6.0 * 0.31, *u[0])
    simulated, recorded = np.empty((grid.n_steps + 1, 6)), np.empty((grid.n_steps + 1, 6))
    costs = _integrate(PACKED, u, grid.step, x0, theta_d, 0.31, simulated, 1)
    j1, j2, partials, substeps = _record(PACKED, u, grid.step, x0, theta_d, 0.31, recorded, 0.1, math.inf)
    assert np.all(np.isfinite(simulated))
    assert (j1, j2) == costs
    assert np.array_equal(simulated, recorded)
    assert partials.shape == (4 * substeps.sum(), 13) and (substeps.max() > 1) == stiff


def test_a_pass_cut_off_stops_where_its_cost_passes_the_cutoff_with_the_full_pass_prefix():
    """The cost so far only grows; the pass stops at the first step past the cutoff, its J1 and J2 the
    full pass's sums up to that step (lower bounds), its states the full pass's up to there; a cutoff at
    or above the full J changes nothing."""
    td = TaskDerivatives.of(P, default_task().replace(frequency=6.0))
    linear = load_coefficients(CONFIG / "coefficients_6hz.yaml").linear
    full = td.record(linear)
    assert full.complete
    for fraction in (0.05, 0.5, 0.9):
        cutoff = fraction * full.cost
        cut = td.record(linear, cutoff=cutoff)
        k = cut.substeps.size
        assert not cut.complete and 0 < k < td.n_steps
        assert cutoff < cut.cost <= full.cost and cut.effort <= full.effort and cut.tracking <= full.tracking
        assert np.array_equal(cut.states[: k + 1], full.states[: k + 1])
        shorter = TaskDerivatives(td.packed, td.step, td.basis[: 2 * k - 1], td.theta_d[:k], td.amplitude,
                                  td.effort_weight, td.theta0, td.omega0).record(linear)
        # the cost of the steps before k, over the whole horizon, is still at or below the cutoff
        assert shorter.cost <= cutoff * td.n_steps / (k - 1)
        with pytest.raises(ValueError, match="cut off"):
            td.gradient(cut)
    same = td.record(linear, cutoff=full.cost)
    assert same.complete and same.cost == full.cost and np.array_equal(same.partials, full.partials)


# --- partials of the model's scalar functions -------------------------------------------------------------


@pytest.mark.parametrize("a", [-0.2, 0.005, A_MIN, 0.3, 1.0, 1.4])
def test_clamp_slope_is_the_branch_taken(a):
    # at a_min and 1 the value passes through (slope 1): the one-sided derivative into [a_min, 1]
    h = 1e-7
    inward = h if a <= A_MIN else -h
    assert clamp_activation_slope(a, A_MIN) == pytest.approx(
        (clamp_activation(a + inward, A_MIN) - clamp_activation(a, A_MIN)) / inward, abs=1e-6)


@pytest.mark.parametrize("l_norm", [0.5, 0.9, 1.0, 1.3, 1.6])
def test_active_force_length_slope(l_norm):
    gamma = P.muscle.active_shape
    fd = (active_force_length(l_norm + 1e-6, gamma) - active_force_length(l_norm - 1e-6, gamma)) / 2e-6
    assert active_force_length_slope(l_norm, gamma, active_force_length(l_norm, gamma)) == pytest.approx(
        fd, rel=1e-8, abs=1e-10)


# f_ce as a fraction of a f_l: below the band, shortening, lengthening, above the band (edge 1.33 a f_l)
@pytest.mark.parametrize("force_fraction", [-0.3, 0.2, 0.8, 1.2, 1.5])
@pytest.mark.parametrize("a", [0.05, 0.5, 1.0])
@pytest.mark.parametrize("f_l", [0.6, 1.0])
def test_fiber_velocity_partials(force_fraction, a, f_l):
    f_ce = force_fraction * a * f_l
    v, dv_df = fiber_velocity(a, f_l, f_ce, AF, FLEN)
    dv_da, dv_dfl = fiber_velocity_partials(a, f_l, f_ce, v, AF, FLEN)
    fd = _central(lambda y: fiber_velocity(y[0], y[1], y[2], AF, FLEN)[0], np.array([a, f_l, f_ce]), np.full(3, 1e-7))
    exact = np.array([dv_da, dv_dfl, dv_df])
    np.testing.assert_allclose(exact, fd, rtol=0, atol=1e-7 * np.abs(exact).max())


def test_fiber_velocity_partials_at_isometric_are_the_shortening_branch():
    # f_ce = a f_l exactly is Thelen's kink (dv/df_ce = s/(5 a f_l) shortening, s/(10 a f_l) lengthening,
    # s = 0.25 + 0.75 a, with Af = 0.25 and Flen = 1.4):
    # the code takes the shortening branch, f_ce <= a f_l, reached by a larger a or a smaller f_ce
    a, f_l = 0.4, 0.9
    f_ce = a * f_l
    v, dv_df = fiber_velocity(a, f_l, f_ce, AF, FLEN)
    dv_da, _ = fiber_velocity_partials(a, f_l, f_ce, v, AF, FLEN)
    h = 1e-9
    assert dv_df == pytest.approx((v - fiber_velocity(a, f_l, f_ce - h, AF, FLEN)[0]) / h, rel=1e-6)
    assert dv_da == pytest.approx((fiber_velocity(a + h, f_l, f_ce, AF, FLEN)[0] - v) / h, rel=1e-6)
    assert dv_df != pytest.approx((fiber_velocity(a, f_l, f_ce + h, AF, FLEN)[0] - v) / h, rel=0.1)


@pytest.mark.parametrize(("u", "a"), [(0.8, 0.2), (0.1, 0.7), (0.005, 0.3), (1.3, 0.5), (0.6, 0.005), (0.4, 0.4)])
def test_activation_rate_partials(u, a):
    t1, t2 = P.muscle.activation_time_constant, P.muscle.deactivation_time_constant
    drate_du, drate_da = activation_rate_partials(u, a, t1, t2, A_MIN)
    rate = lambda uu, aa: activation_rate(uu, aa, t1, t2, A_MIN)  # noqa: E731
    h = 1e-8
    # u == a: the code takes the falling branch (u > a is false), reached by a smaller u or a larger a;
    # a below a_min is clamped (slope 0), reached from either side
    du = (rate(u, a) - rate(u - h, a)) / h if u == a else (rate(u + h, a) - rate(u - h, a)) / (2 * h)
    da = (rate(u, a + h) - rate(u, a)) / h if u == a else (rate(u, a + h) - rate(u, a - h)) / (2 * h)
    assert drate_du == pytest.approx(du, rel=1e-6, abs=1e-6)
    assert drate_da == pytest.approx(da, rel=1e-6, abs=1e-6)


# (a, l_ce, l_mt): toe region, linear tendon region with a stretched fibre (passive force), slack tendon; an
# activation below a_min and one above 1, which the clamp holds (dv/da = 0)
@pytest.mark.parametrize(("a", "l_ce", "l_mt"), [(0.3, 0.175, 0.3285), (0.9, 0.19, 0.3465), (0.5, 0.16, 0.3),
                                                 (0.005, 0.175, 0.3285), (1.2, 0.19, 0.3465)])
@pytest.mark.parametrize("base", [L.FLEXOR, L.EXTENSOR])
def test_contraction_partials(a, l_ce, l_mt, base):
    *values, dv_da, dv_dlce, dv_dlmt, dft_dlmt = contraction_with_partials(a, l_ce, l_mt, PACKED, base)
    assert tuple(values) == contraction(a, l_ce, l_mt, PACKED, base)  # the simulator's numbers, to the bit
    x = np.array([a, l_ce, l_mt])
    fd = _central(lambda y: np.array(contraction(y[0], y[1], y[2], PACKED, base)[:2]), x, np.array([1e-7, 1e-9, 1e-9]))
    # rows (v, f_t); columns (a, l_ce, l_mt); the differences round to eps |v| / 1e-9 ~ 2e-7 (1/s)
    np.testing.assert_allclose([dv_da, dv_dlce, dv_dlmt], fd[0], rtol=1e-6, atol=1e-6 * max(1.0, np.abs(fd[0]).max()))
    np.testing.assert_allclose([0.0, -dft_dlmt, dft_dlmt], fd[1], rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("a", [A_MIN, 0.2, 0.7, 1.0])
@pytest.mark.parametrize("theta", [-0.3, 0.0, 0.4])
def test_static_fiber_length_slope_by_implicit_function_theorem(a, theta):
    for base in (L.FLEXOR, L.EXTENSOR):
        l_mt = musculotendon_length(theta, PACKED, base)
        l_ce = static_fiber_length(a, l_mt, PACKED, base)
        h = 1e-8  # one-sided at the ends: its O(h) error was 1.7e-5 with h = 1e-6
        # into [a_min, 1] at its ends, where the clamp passes the value through
        lo, hi = (a, a + h) if a == A_MIN else ((a - h, a) if a == 1.0 else (a - h, a + h))
        fd = (static_fiber_length(hi, l_mt, PACKED, base) - static_fiber_length(lo, l_mt, PACKED, base)) / (hi - lo)
        assert static_fiber_length_slope(a, l_mt, l_ce, PACKED, base) == pytest.approx(fd, rel=1e-5)


@pytest.mark.parametrize("state", [
    (0.1, 2.0, 0.3, 0.6, 0.176, 0.181, 0.5, 0.2),  # tapping-like: both tendons taut
    (-0.2, -5.0, 0.8, 0.05, 0.170, 0.185, 0.1, 0.9),  # both deactivating/activating the other way
    (0.3, 0.0, 0.02, 0.9, 0.185, 0.172, 0.6, 0.3),  # flexor fibre stretched beyond L_opt
])
def test_derivative_partials_are_the_state_jacobian(state):
    """All 48 partials of derivatives() (6 rates by 6 states and 2 excitations), zeros included; the
    derivatives themselves are the simulator's to the bit."""
    x = np.array(state)
    steps = np.concatenate([1e-7 * STATE_SCALE, [1e-7, 1e-7]])
    fd = _central(lambda y: np.array(derivatives(*y, PACKED)[:6]), x, steps)
    both = derivatives_with_partials(*x, PACKED)
    assert both[:7] == derivatives(*x, PACKED)
    d = both[7:]
    exact = np.zeros((6, 8))
    exact[0, 1] = 1.0
    exact[1, [0, 4, 5]] = d[0:3]
    exact[2, [2, 6]] = d[3:5]
    exact[3, [3, 7]] = d[5:7]
    exact[4, [0, 2, 4]] = d[7:10]
    exact[5, [0, 3, 5]] = d[10:13]
    scale = np.abs(exact).max(axis=1, keepdims=True)
    np.testing.assert_allclose(exact / scale, fd / scale, atol=1e-6)


def test_quadratic_weights_reproduce_the_interpolation():
    y = np.array([0.3, -0.7, 1.9])
    for s in (0.0, 0.125, 0.5, 0.8, 1.0):
        assert np.dot(quadratic_weights(s), y) == pytest.approx(_quadratic(*y, s), abs=1e-15)
    assert quadratic_weights(0.0) == (1.0, 0.0, 0.0)
    assert quadratic_weights(0.5) == (0.0, 1.0, 0.0)
    assert quadratic_weights(1.0) == (0.0, 0.0, 1.0)


@pytest.mark.parametrize(("u_f", "u_e"), [(0.2, 0.6), (0.005, 0.4), (0.9, A_MIN)])
def test_start_sensitivity_matches_differences_of_the_default_start(u_f, u_e):
    theta, omega = 0.1, 2.0
    x0 = _static_start(PACKED, theta, omega, u_f, u_e)
    exact = start_sensitivity(PACKED, x0, u_f, u_e)
    h = 1e-7
    columns = []
    for j, u in enumerate((u_f, u_e)):
        # at u = a_min the clamp passes the value through upwards: one-sided there
        lo, hi = (u, u + h) if u == A_MIN else (u - h, u + h)
        at = lambda v: _static_start(PACKED, theta, omega, *((v, u_e) if j == 0 else (u_f, v)))  # noqa: E731, B023
        columns.append((at(hi) - at(lo)) / (hi - lo))
    np.testing.assert_allclose(exact, np.column_stack(columns), rtol=1e-5, atol=1e-12)


# --- trajectory derivatives -------------------------------------------------------------------------------


@pytest.mark.parametrize("frequency", [2.0, 6.0])
def test_cost_gradients_at_random_feasible_sets(frequency):
    """Each set's best of three steps: a step that straddles a branch switch (6 of the 36 set-step pairs here,
    errors up to 1.5e-3) is no derivative, the other steps then agree (rounding: ~1e-9 at 1e-6, 1e-7 at 1e-8)."""
    t = Setup(frequency)
    rng = np.random.default_rng(int(frequency))
    for _ in range(6):
        linear = _random_feasible(rng)
        g = t.derivatives.cost_gradient(linear)
        errors = []
        for h in (1e-6, 1e-7, 1e-8):
            fd1, fd2 = t.fd_cost_gradients(linear, h)
            errors.append(max(_relative(g.d_effort.ravel(), fd1), _relative(g.d_tracking.ravel(), fd2)))
        assert min(errors) < 1e-6  # measured at most 1.7e-7


def test_cost_gradient_at_the_6hz_optimum(task6):
    linear = load_coefficients(CONFIG / "coefficients_6hz.yaml").linear
    g = task6.derivatives.cost_gradient(linear)
    fd1, fd2 = task6.fd_cost_gradients(linear, 1e-7)
    assert _relative(g.d_effort.ravel(), fd1) < 1e-6  # measured 7.8e-9
    assert _relative(g.d_tracking.ravel(), fd2) < 1e-6  # measured 1.7e-7
    mu = task6.task.effort_weight
    np.testing.assert_allclose(g.gradient, mu * g.d_effort + (1 - mu) * g.d_tracking, rtol=1e-14)


def test_cost_gradient_at_the_2hz_optimum_where_the_flexor_idles_at_its_switch(task2):
    """At 2 Hz the flexor idles (u_f within 2.6e-4 of a_min, a_f close behind): its u - a stays within
    1e-7 for many stages, so a step of 1e-7 in a flexor coefficient flips the activation law's
    rising/falling branch at dozens of stages (measured 70) and its central difference is off by 2e-3.
    The extensor block is smooth there; the flexor block agrees with a step that flips no branch."""
    linear = load_coefficients(CONFIG / "example_coefficients.yaml").linear
    g = task2.derivatives.cost_gradient(linear)
    exact = g.gradient.ravel()
    _, _, J = task2.sim.costs(np.vstack([linear.ravel() + 1e-7 * np.eye(30), linear.ravel() - 1e-7 * np.eye(30)]))
    fd = (J[:30] - J[30:]) / 2e-7
    assert np.abs(exact[15:] - fd[15:]).max() < 1e-6 * np.abs(exact).max()  # measured 1.6e-8
    flips_at = {}
    for h in (1e-7, 1e-9):
        for i in (7, 14):
            e = h * np.eye(30)[i].reshape(2, -1)
            flips = _rising(task2.derivatives, linear + e) != _rising(task2.derivatives, linear - e)
            flips_at[h, i] = int(flips.sum())
    assert flips_at[1e-7, 7] > 0 and flips_at[1e-7, 14] > 0
    assert flips_at[1e-9, 7] == 0 and flips_at[1e-9, 14] == 0
    _, _, J = task2.sim.costs(np.vstack([linear.ravel() + 1e-9 * np.eye(30), linear.ravel() - 1e-9 * np.eye(30)]))
    fd = (J[:30] - J[30:]) / 2e-9
    assert np.abs(exact[:15] - fd[:15]).max() < 1e-6 * np.abs(exact).max()  # measured 1.4e-7 (rounding)


def test_start_state_gradient(task6):
    """dJ/dx0 from an explicit start off the model's kinks: the default start sits on two of them (a = u(0),
    the activation switch, and v = 0, Thelen's force-velocity kink), so it is moved off both."""
    linear = load_coefficients(CONFIG / "coefficients_6hz.yaml").linear
    x0, _ = task6.derivatives.start(linear)
    x0 = x0 + np.array([0.0, 0.0, 0.03, 0.03, -1e-4, -1e-4])
    g = task6.derivatives.cost_gradient(linear, x0)
    fd = _central(lambda x: task6.cost_from(linear, x), x0, 1e-6 * STATE_SCALE)
    assert _relative(g.gradient_start * STATE_SCALE, fd * STATE_SCALE) < 1e-6  # measured 2.7e-7


def test_start_state_gradient_at_the_static_start_is_the_branch_taken(task6):
    """At the default start v = 0: the fibre-length derivative is the one-sided one on the side whose
    force-velocity branch the code took (f_ce <= a f_l shortening, else lengthening, decided at rounding)."""
    linear = load_coefficients(CONFIG / "coefficients_6hz.yaml").linear
    x0, _ = task6.derivatives.start(linear)
    g = task6.derivatives.cost_gradient(linear, x0)
    for j, base in ((0, L.FLEXOR), (1, L.EXTENSOR)):
        _, f_t, _, f_pe, _, f_l, a_c = _fiber_forces(x0[2 + j], x0[4 + j], musculotendon_length(x0[0], PACKED, base),
                                                     PACKED, base)
        side = 1.0 if f_t - f_pe <= a_c * f_l else -1.0  # a longer fibre slackens the tendon: shortening
        e = np.zeros(6)
        e[4 + j] = side * 1e-10
        one_sided = (task6.cost_from(linear, x0 + e) - task6.cost_from(linear, x0)) / e[4 + j]
        other_side = (task6.cost_from(linear, x0) - task6.cost_from(linear, x0 - e)) / e[4 + j]
        assert g.gradient_start[4 + j] == pytest.approx(one_sided, rel=1e-4)  # measured 6e-6 and 9e-6
        assert g.gradient_start[4 + j] != pytest.approx(other_side, rel=1e-3)


def test_central_difference_error_falls_as_h_squared_until_rounding():
    """Where J is smooth (30 ms from rest, u above a throughout: no branch of the model switches), the
    error of the central difference along a direction falls 100-fold per decade of h, then rounding."""
    grid = TimeGrid.make(0.03, P.simulation.time_step)
    basis = fourier_basis(6.0, grid.stage_times, 7)
    theta_d = _desired_angle(grid.stage_times[::2], 0.31, 6.0)
    td = TaskDerivatives(PACKED, grid.step, basis, theta_d, 0.31, 0.1, 0.0, 0.0)
    rng = np.random.default_rng(3)
    linear = np.zeros((2, 15))
    linear[:, 0] = [1.2, 1.0]
    linear[:, 1:] = rng.normal(0.0, 0.02, (2, 14))
    x0 = _static_start(PACKED, 0.0, 0.0, 0.05, 0.05)
    direction = rng.normal(size=30)
    direction /= np.linalg.norm(direction)

    def cost(c):
        u = np.ascontiguousarray(basis @ c.reshape(2, 15).T)
        states = np.empty((grid.n_steps + 1, 6))
        j1, j2 = _integrate(PACKED, u, grid.step, x0, theta_d, 0.31, states, 1)
        return 0.1 * j1 + 0.9 * j2, u, states

    _, u, states = cost(linear.ravel())
    assert np.all(u[::2] > states[:, 2:4])  # the premise: rising all along, both muscles
    exact = td.cost_gradient(linear, x0).gradient.ravel() @ direction
    steps = np.array([1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7])
    errors = np.array([abs((cost(linear.ravel() + h * direction)[0] - cost(linear.ravel() - h * direction)[0]) / (2 * h)
                           - exact) / abs(exact) for h in steps])
    slopes = np.diff(np.log10(errors[:3])) / np.diff(np.log10(steps[:3]))
    np.testing.assert_allclose(slopes, 2.0, atol=0.1)  # measured 1.97, 2.00
    assert errors.min() < 1e-8  # measured 2e-9 at h = 1e-4
    assert errors[-1] > errors.min()  # and rounding takes over below: 4.7e-7 at h = 1e-7


def test_residual_jacobian_matches_differences_of_the_residuals(task6):
    rng = np.random.default_rng(11)
    linear = load_coefficients(CONFIG / "coefficients_6hz.yaml").linear
    linear = linear + np.concatenate([[0.0], rng.normal(0, 0.002, 14)])[None]  # near, not at, the optimum
    r, R = task6.derivatives.residual_jacobian(linear)
    objective = Objective(P, task6.task)
    x = linear.ravel()
    E = 1e-7 * np.eye(30)
    rows = objective.residuals(np.vstack([x + E, x - E]))
    fd = (rows[:30] - rows[30:]).T / 2e-7
    assert _relative(R, fd) < 1e-6  # measured 1.3e-8
    g = task6.derivatives.cost_gradient(linear)
    # the tangent and adjoint passes are independent: J = r'r, so dJ/dc = 2 R'r (measured 1.5e-15 apart)
    np.testing.assert_allclose(2.0 * R.T @ r, g.gradient.ravel(), rtol=0, atol=1e-11 * np.abs(g.gradient).max())


def _one_period(frequency: float) -> TaskDerivatives:
    return TaskDerivatives.of(P, default_task().replace(frequency=frequency, cycles=1))


def _end_state(td: TaskDerivatives, linear: np.ndarray, x0: np.ndarray) -> np.ndarray:
    u = np.ascontiguousarray(td.basis @ linear.reshape(2, -1).T)
    out = np.empty((2, 6))
    _integrate(PACKED, u, td.step, x0, td.theta_d, td.amplitude, out, td.n_steps)
    return out[1]


# coefficient steps: at 2 Hz a flexor step of 1e-7 or 1e-8 flips the idle flexor's activation switch (3.4e-3,
# 3.6e-3 off; 1e-9 agrees to 2.8e-7); at 6 Hz 1e-7 agrees to 5.2e-8 and 1e-9 is rounding (3.9e-6)
@pytest.mark.parametrize("frequency, path, coefficient_step",
                         [(2.0, "example_coefficients.yaml", 1e-9), (6.0, "coefficients_6hz.yaml", 1e-7)])
def test_period_map_jacobian(frequency, path, coefficient_step):
    """dx(T)/dx0 (6x6) and dx(T)/dc over one period, from the state after one period of the optimum."""
    linear = load_coefficients(CONFIG / path).linear
    td = _one_period(frequency)
    x_start, _ = td.start(linear)
    x0 = _end_state(td, linear, x_start)  # a state on the tapping motion, off the start's kinks
    jac = td.end_state_jacobian(linear, x0)
    np.testing.assert_allclose(jac.state, _end_state(td, linear, x0), rtol=1e-12)
    # a step of 1e-7: at 2 Hz a_f (0.0102, u_f close by) flips the activation switch at larger steps (the
    # a_f column then is 6e-5 off at 1e-6, 6e-4 at 1e-5, falling as h: kinks, not truncation)
    fd = _central(lambda x: _end_state(td, linear, x), x0, 1e-7 * STATE_SCALE)
    # in units of the state scales (a similarity: the Floquet multipliers are unchanged)
    scaled = jac.d_start * STATE_SCALE[None, :] / STATE_SCALE[:, None]
    assert _relative(scaled, fd * STATE_SCALE[None, :] / STATE_SCALE[:, None]) < 1e-6  # measured 4.4e-8, 2.8e-8
    # the dominant Floquet multiplier (0.85 at 2 Hz, 0.99 at 6 Hz; the others are activation and fibre decay,
    # below 5e-3): eigenvalues of this non-normal matrix amplify the entries' errors, measured 1.5e-6, 6.7e-7
    dominant = [max(np.linalg.eigvals(m), key=abs) for m in (jac.d_start, fd)]
    assert dominant[0] == pytest.approx(dominant[1], rel=1e-5)
    fd_c = _central(lambda c: _end_state(td, c.reshape(2, -1), x0), linear.ravel(), np.full(30, coefficient_step))
    assert _relative(jac.d_coefficients / STATE_SCALE[:, None], fd_c / STATE_SCALE[:, None]) < 1e-6


@pytest.mark.parametrize("stiff", [False, True])
def test_the_start_directions_alone_and_the_coefficient_jacobian_later_are_the_full_pass_bit_for_bit(stiff):
    """Newton's iterations for the steady cycle follow only the six start directions; the coefficient columns come
    later from the same run. Each column's arithmetic is its own: both are one 36-column pass's to the last bit
    (the 6 Hz optimum over one period, and a stiff start with substeps)."""
    linear = load_coefficients(CONFIG / "coefficients_6hz.yaml").linear
    if stiff:
        grid = TimeGrid.make(0.05, 5e-3)
        td = TaskDerivatives(PACKED, grid.step, fourier_basis(6.0, grid.stage_times, 7),
                             _desired_angle(grid.stage_times[::2], 0.31, 6.0), 0.31, 0.1, 0.0, 0.0)
        x0 = np.array([0.0, 0.0, 0.5, 0.5, 0.25, 0.1])
    else:
        td = _one_period(6.0)
        x0 = _end_state(td, linear, td.start(linear)[0])
    run = td.record(linear, x0)
    n = td.size
    full = np.zeros((6, n + 6))  # one pass in all 36 directions: coefficients first, then the start's
    full[:, n:] = np.eye(6)
    _tangent(run.partials, run.substeps, td.basis, td.step, full, np.empty((0, 3, n + 6)))
    start_only = td.end_state_jacobian(linear, x0, coefficients=False)
    assert start_only.d_coefficients is None and (start_only.run.substeps.max() > 1) == stiff
    assert np.array_equal(start_only.d_start, full[:, n:]) and np.array_equal(start_only.state, run.states[-1])
    assert np.array_equal(td.coefficient_jacobian(start_only.run), full[:, :n])
    assert np.array_equal(td.end_state_jacobian(linear, x0).d_coefficients, full[:, :n])


def test_substeps_are_differentiated_with_their_count_fixed():
    """A stiff start (slack extensor tendon, stretched fibre) with 5 ms steps: 8 substeps at first."""
    grid = TimeGrid.make(0.05, 5e-3)
    basis = fourier_basis(4.0, grid.stage_times, 7)
    theta_d = _desired_angle(grid.stage_times[::2], 0.31, 4.0)
    td = TaskDerivatives(PACKED, grid.step, basis, theta_d, 0.31, 0.1, 0.0, 0.0)
    linear = np.zeros((2, 15))
    linear[:, 0] = [0.6, 1.4]
    linear[:, 1:] = np.random.default_rng(0).normal(0, 0.03, (2, 14))
    x0 = np.array([0.0, 0.0, 0.5, 0.5, 0.25, 0.1])
    u0 = basis[0] @ linear.T
    assert derivatives(*x0, *u0, PACKED)[6] * grid.step > 2 * 2.0  # |lambda h| beyond 2 twice: substeps
    jac = td.end_state_jacobian(linear, x0)
    fd = _central(lambda x: _end_state(td, linear, x), x0, 1e-6 * STATE_SCALE)
    scale = STATE_SCALE[None, :] / STATE_SCALE[:, None]
    assert _relative(jac.d_start * scale, fd * scale) < 1e-6  # measured 2.8e-9

    def cost(c):
        u = np.ascontiguousarray(basis @ c.reshape(2, 15).T)
        j1, j2 = _integrate(PACKED, u, grid.step, x0, theta_d, 0.31, np.empty((0, 6)), 1)
        return 0.1 * j1 + 0.9 * j2

    g = td.cost_gradient(linear, x0)
    assert _relative(g.gradient.ravel(), _central(cost, linear.ravel(), np.full(30, 1e-6))) < 1e-6  # 1.0e-8
