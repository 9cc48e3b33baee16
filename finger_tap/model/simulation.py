"""Forward simulation of the finger: whole trajectories, the batched and the zero-order-hold kernels.

Integrator: classical RK4 with a fixed step (default 0.5 ms, ``simulation.time_step``).
Fixed steps make J a smooth function of the coefficients, which batched finite-difference
gradients need (adaptive step control makes J jump at the tolerance level); RK4's
stability interval (|lambda h| < 2.78) covers the Jacobian eigenvalues met here
(up to about 3e3 1/s, so h < 0.9 ms); the step is chosen for accuracy (theta within
1e-5 rad of a converged reference, see ``test/test_convergence.py``). Excitations are
sampled at the RK4 stage times (every half step), so the series is evaluated once per
grid and not inside the loop. Cost integrals (J1, and J2 against a :class:`Reference`)
use the trapezoid rule on the step grid. Nothing here knows the task: the start state and
the reference are the caller's (:class:`finger_tap.optim.task.Task` makes both).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np
from numba import njit, prange

from finger_tap.errors import InputError
from finger_tap.model import layout as L
from finger_tap.model.dynamics import joint_torque, rk4_step
from finger_tap.model.excitation import Excitation
from finger_tap.model.muscle import contraction, musculotendon_length
from finger_tap.model.plant import Plant
from finger_tap.model.state import State, _static_start, static_start


@dataclass(frozen=True)
class TimeGrid:
    """Fixed-step grid on [0, t_end]: ``n_steps`` steps of ``step`` s, output every ``stride`` steps."""

    t_end: float  #: s
    step: float  #: s
    n_steps: int
    stride: int = 1

    @classmethod
    def make(cls, t_end: float, max_step: float, dt_out: float | None = None) -> TimeGrid:
        """Largest step <= max_step that lands exactly on t_end (and on every output time).

        With ``dt_out`` the output spacing is rounded so a whole number of samples spans t_end.
        """
        if not (math.isfinite(t_end) and t_end > 0):
            raise ValueError(f"t_end must be a positive finite time in s, got {t_end!r}")
        if dt_out is None:
            n = math.ceil(t_end / max_step - 1e-9)
            return cls(t_end, t_end / n, n, 1)
        if not (math.isfinite(dt_out) and 0 < dt_out <= t_end):
            raise ValueError(f"dt_out must be in (0, t_end = {t_end:g}] s, got {dt_out!r}")
        samples = max(1, round(t_end / dt_out))
        stride = math.ceil(t_end / samples / max_step - 1e-9)
        return cls(t_end, t_end / (samples * stride), samples * stride, stride)

    @property
    def stage_times(self) -> np.ndarray:
        """Times of the RK4 stages: every half step, 2 n + 1 values, s."""
        return np.arange(2 * self.n_steps + 1) * (0.5 * self.step)

    def segments(self, max_steps: int) -> list[tuple[int, int]]:
        """(first step, last step) of consecutive stretches of at most ``max_steps`` steps, each a whole number of
        output strides, covering the grid."""
        length = max(self.stride, max_steps // self.stride * self.stride)
        return [(k, min(k + length, self.n_steps)) for k in range(0, self.n_steps, length)]

    def stage_times_of(self, first: int, last: int) -> np.ndarray:
        """The stage times of steps ``first`` to ``last`` (their ends included), s: as :attr:`stage_times` there."""
        return np.arange(2 * first, 2 * last + 1) * (0.5 * self.step)

    @property
    def output_times(self) -> np.ndarray:
        """Times of the stored samples, s."""
        return np.arange(self.n_steps // self.stride + 1) * (self.step * self.stride)


class SimulationError(InputError):
    """The state became non-finite: the plant, the start or the excitation is outside what the model handles."""


def check_finite(states: np.ndarray, t: np.ndarray, *costs: float) -> None:
    """Raise :class:`SimulationError` naming the first sample (time, state) that is not finite."""
    if np.isfinite(states[-1]).all() and all(math.isfinite(c) for c in costs):
        return
    bad = int(np.argmax(~np.isfinite(states).all(axis=1))) if not np.isfinite(states).all() else len(t) - 1
    last = states[max(bad - 1, 0)]
    raise SimulationError(
        f"the state became non-finite at t = {t[bad]:.6g} s (last finite: theta {last[0]:.4g} rad, omega "
        f"{last[1]:.4g} rad/s, fibre lengths {last[4]:.4g}, {last[5]:.4g} m): the start, the excitation or the "
        "plant is outside the range the model handles")


@dataclass(frozen=True)
class Reference:
    """The angle a run is scored against: J2 = mean over the run of ((theta - angle(t)) / scale)^2."""

    angle: Callable[[np.ndarray], np.ndarray]  #: rad at times t (s)
    scale: float  #: rad, normalizes the error (the task amplitude)


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A simulated run. Arrays are sampled at ``t``; per-muscle arrays have columns flexor, extensor.

    ``effort`` (J1) and, with a :class:`Reference`, ``tracking`` (J2) are means over the whole
    run by the trapezoid rule on the integrator's step grid, whatever the output spacing.
    """

    t: np.ndarray  #: s
    theta: np.ndarray  #: rad, MCP angle, flexion positive
    omega: np.ndarray  #: rad/s
    excitation: np.ndarray = field(repr=False)  #: u, (n, 2)
    activation: np.ndarray = field(repr=False)  #: a, (n, 2)
    fiber_length: np.ndarray = field(repr=False)  #: l_ce, m, (n, 2)
    fiber_velocity: np.ndarray = field(repr=False)  #: v_ce, m/s, (n, 2), negative shortening
    tendon_force: np.ndarray = field(repr=False)  #: N, (n, 2)
    muscle_torque: np.ndarray = field(repr=False)  #: N m, net muscle torque r_f F_f - r_e F_e
    effort: float = 0.0  #: J1, mean of a_f^2 + a_e^2
    theta_desired: np.ndarray | None = field(default=None, repr=False)  #: rad, the reference at t
    tracking: float | None = None  #: J2, mean of ((theta - theta_desired) / scale)^2

    CSV_COLUMNS = (
        "t", "theta", "omega", "theta_desired", "u_flexor", "u_extensor", "a_flexor", "a_extensor",
        "lce_flexor", "lce_extensor", "vce_flexor", "vce_extensor", "force_flexor", "force_extensor",
    )

    def state(self, i: int) -> State:
        """The state at sample ``i`` (negative counts from the end)."""
        return State.of(self.theta[i], self.omega[i], self.activation[i], self.fiber_length[i])

    def table(self) -> np.ndarray:
        """(n, 14) array in :attr:`CSV_COLUMNS` order (a run with a reference: theta_desired is a column)."""
        if self.theta_desired is None:
            raise ValueError("a trajectory simulated without a reference has no theta_desired column")
        return np.column_stack([
            self.t, self.theta, self.omega, self.theta_desired, self.excitation, self.activation,
            self.fiber_length, self.fiber_velocity, self.tendon_force,
        ])

    def write_csv(self, file, header: bool = True) -> None:
        """CSV rows of :attr:`table` (SI units) to an open text file or a path, after a header row of
        :attr:`CSV_COLUMNS` unless ``header`` is False (the later segments of a long run)."""
        np.savetxt(file, self.table(), delimiter=",", header=",".join(self.CSV_COLUMNS) if header else "",
                   comments="", fmt="%.10g")


@njit(cache=True, error_model="numpy")
def _integrate(p, u, h, x0, theta_ref, scale, out, stride):
    """RK4 over the grid; u (2n+1, 2) at half steps, theta_ref (n+1,) rad. Fills ``out`` every stride steps.

    Returns the means of a_f^2 + a_e^2 and of ((theta - theta_ref) / scale)^2 by the trapezoid
    rule (J1, J2). ``out`` may have zero rows (costs only).
    """
    n = (u.shape[0] - 1) // 2
    x0_, x1, x2, x3, x4, x5 = x0[0], x0[1], x0[2], x0[3], x0[4], x0[5]
    store = out.shape[0] > 0
    if store:
        out[0, 0], out[0, 1], out[0, 2], out[0, 3], out[0, 4], out[0, 5] = x0_, x1, x2, x3, x4, x5
    e_prev = x2 * x2 + x3 * x3
    r = (x0_ - theta_ref[0]) / scale
    t_prev = r * r
    j1 = 0.0
    j2 = 0.0
    for k in range(n):
        x0_, x1, x2, x3, x4, x5 = rk4_step(
            x0_, x1, x2, x3, x4, x5,
            u[2 * k, 0], u[2 * k, 1], u[2 * k + 1, 0], u[2 * k + 1, 1], u[2 * k + 2, 0], u[2 * k + 2, 1],
            h, p,
        )
        e = x2 * x2 + x3 * x3
        r = (x0_ - theta_ref[k + 1]) / scale
        tr = r * r
        j1 += 0.5 * h * (e_prev + e)
        j2 += 0.5 * h * (t_prev + tr)
        e_prev = e
        t_prev = tr
        if store and (k + 1) % stride == 0:
            i = (k + 1) // stride
            out[i, 0], out[i, 1], out[i, 2], out[i, 3], out[i, 4], out[i, 5] = x0_, x1, x2, x3, x4, x5
    t_end = n * h
    return j1 / t_end, j2 / t_end


@njit(cache=True, error_model="numpy")
def _excitation_samples(basis, coefficients):
    """u (2n+1, 2) = basis (2n+1, 2K+1) @ coefficients' (2, 2K+1), in a buffer of its own."""
    n_stage, n_coef = basis.shape
    u = np.zeros((n_stage, 2))
    for j in range(n_stage):
        for m in range(2):
            acc = 0.0
            for k in range(n_coef):
                acc += basis[j, k] * coefficients[m, k]
            u[j, m] = acc
    return u


@njit(cache=True, error_model="numpy", nogil=True)
def _set_costs(p, basis, coefficients, h, theta_ref, scale, theta0, omega0):
    """(J1, J2) of one linear-form set (2, 2K+1) from the static start at (theta0, omega0) for u(0), its
    excitations on the stage grid of ``basis`` (2n+1, 2K+1)."""
    u = _excitation_samples(basis, coefficients)
    x0 = _static_start(p, theta0, omega0, u[0, 0], u[0, 1])
    return _integrate(p, u, h, x0, theta_ref, scale, np.empty((0, 6)), 1)


@njit(cache=True, error_model="numpy", nogil=True)
def _set_costs_from(p, basis, coefficients, h, theta_ref, scale, x0):
    """(J1, J2) of one linear-form set (2, 2K+1) from the given start state x0 (6,)."""
    return _integrate(p, _excitation_samples(basis, coefficients), h, x0, theta_ref, scale, np.empty((0, 6)), 1)


@njit(cache=True, parallel=True, error_model="numpy")
def _batch_costs(p, basis, coefficients, h, theta_ref, scale, theta0, omega0):
    """(B, 2) array of (J1, J2) for (B, 2, 2K+1) linear-form coefficients, in parallel over B."""
    result = np.empty((coefficients.shape[0], 2))
    for i in prange(coefficients.shape[0]):
        result[i, 0], result[i, 1] = _set_costs(p, basis, coefficients[i], h, theta_ref, scale, theta0, omega0)
    return result


@njit(cache=True, parallel=True, error_model="numpy")
def _batch_costs_from(p, basis, coefficients, h, theta_ref, scale, x0):
    """(B, 2) array of (J1, J2) for (B, 2, 2K+1) linear-form coefficients, all from x0 (6,), in parallel."""
    result = np.empty((coefficients.shape[0], 2))
    for i in prange(coefficients.shape[0]):
        result[i, 0], result[i, 1] = _set_costs_from(p, basis, coefficients[i], h, theta_ref, scale, x0)
    return result


@njit(cache=True, parallel=True, error_model="numpy")
def _batch_states(p, u, h, theta_ref, scale, theta0, omega0):
    """(B, n + 1, 6) states on the step grid for B excitation grids u (B, 2n + 1, 2), in parallel."""
    out = np.empty((u.shape[0], (u.shape[1] - 1) // 2 + 1, 6))
    for i in prange(u.shape[0]):
        x0 = _static_start(p, theta0, omega0, u[i, 0, 0], u[i, 0, 1])
        _integrate(p, u[i], h, x0, theta_ref, scale, out[i], 1)
    return out


@njit(cache=True, error_model="numpy")
def _integrate_held(p, x0, commands, substeps, h):
    """States (n, 6) at the end of each command interval; command i (u_f, u_e) held over interval i."""
    out = np.empty((commands.shape[0], 6))
    x0_, x1, x2, x3, x4, x5 = x0[0], x0[1], x0[2], x0[3], x0[4], x0[5]
    for i in range(commands.shape[0]):
        uf, ue = commands[i, 0], commands[i, 1]
        for _ in range(substeps):
            x0_, x1, x2, x3, x4, x5 = rk4_step(x0_, x1, x2, x3, x4, x5, uf, ue, uf, ue, uf, ue, h, p)
        out[i, 0], out[i, 1], out[i, 2], out[i, 3], out[i, 4], out[i, 5] = x0_, x1, x2, x3, x4, x5
    return out


def integrate_held(packed: np.ndarray, x0: np.ndarray, commands: np.ndarray, substeps: int,
                   h: float) -> np.ndarray:
    """Zero-order hold: the states (n, 6) after each of n command intervals of ``substeps`` RK4 steps of h (s).

    ``commands`` (n, 2) are (u_flexor, u_extensor), each held over its interval, from state
    ``x0`` (6,); ``packed`` is :attr:`Plant.packed` (packed once by the caller: a
    stream integrator calls this for every batch of commands it receives) or a writable copy of it.

    The arrays reach the kernel with one set of flags whoever calls (``packed`` read-only,
    ``x0`` and ``commands`` writable): numba compiles once per set, and a stepper passing its
    writable plant copy compiled the whole model again inside its first timed step (1-2 s on
    a cold cache, the loop's commands held meanwhile).
    """
    if packed.flags.writeable:
        packed = packed.view()
        packed.setflags(write=False)
    commands = np.require(commands, float, ("C", "W")).reshape(-1, 2)
    return _integrate_held(packed, np.require(x0, float, ("C", "W")), commands, int(substeps), float(h))


@njit(cache=True, error_model="numpy")
def _muscle_outputs(p, states):
    """Fibre velocity (m/s), tendon force (N) per muscle and net muscle torque (N m) at each state."""
    n = states.shape[0]
    v = np.empty((n, 2))
    f = np.empty((n, 2))
    torque = np.empty(n)
    for i in range(n):
        theta = states[i, 0]
        lmt_f = musculotendon_length(theta, p, L.FLEXOR)
        lmt_e = musculotendon_length(theta, p, L.EXTENSOR)
        v[i, 0], ft_f, _ = contraction(states[i, 2], states[i, 4], lmt_f, p, L.FLEXOR)
        v[i, 1], ft_e, _ = contraction(states[i, 3], states[i, 5], lmt_e, p, L.EXTENSOR)
        f[i, 0] = ft_f * p[L.FLEXOR + L.F_MAX]
        f[i, 1] = ft_e * p[L.EXTENSOR + L.F_MAX]
        torque[i] = joint_torque(ft_f, ft_e, p)
    return v, f, torque


def muscle_outputs(plant: Plant, states: np.ndarray):
    """(fiber_velocity (n, 2) m/s, tendon_force (n, 2) N, muscle_torque (n,) N m) of states (n, 6)."""
    return _muscle_outputs(plant.packed, np.require(states, float, ("C", "W")).reshape(-1, 6))


def load_stream_kernels(plant: Plant, substeps: int, h: float) -> None:
    """Load the compiled kernels a command stream's integrator calls (the excitation series, the static start,
    held-command integration of ``substeps`` RK4 steps of ``h`` s, the muscle outputs) before its timed loop.

    On a cold numba cache this compiles them into the file cache (tens of seconds on 2 cores),
    where the other processes find them.
    """
    u = Excitation(1.0, np.zeros(3), np.zeros(3)).evaluate(0.0)[0]
    start = static_start(plant, 0.0, 0.0, u)
    muscle_outputs(plant, integrate_held(plant.packed, start.array, np.zeros((1, 2)), substeps, h))


#: Steps integrated per segment of a long run: its memory (excitation basis, states) is about 30 MB at most.
SEGMENT_STEPS = 100_000


def simulate(plant: Plant, excitation: Excitation, start: State, t_end: float, dt_out: float | None = None,
             reference: Reference | None = None) -> Trajectory:
    """Simulate the finger driven by ``excitation`` from ``start`` for ``t_end`` s.

    ``dt_out`` (s) sets the output spacing (default: every step); with ``reference`` the run
    is also scored against that angle (``Trajectory.tracking``, J2). Raises
    :class:`SimulationError` if the state becomes non-finite.
    """
    parts = list(simulate_segments(plant, excitation, start, t_end, dt_out, reference))
    if len(parts) == 1:
        return parts[0]
    return join(parts)


def simulate_segments(plant: Plant, excitation: Excitation, start: State, t_end: float,
                      dt_out: float | None = None, reference: Reference | None = None,
                      max_steps: int = SEGMENT_STEPS) -> Iterator[Trajectory]:
    """:func:`simulate` as consecutive segments of at most ``max_steps`` steps, so a long run needs the memory of
    one segment: each is a Trajectory of its own samples (the first includes t = 0, the others start one
    sample after the previous end) whose ``effort`` and ``tracking`` are the means over the run so far."""
    grid = TimeGrid.make(float(t_end), plant.simulation.time_step, dt_out)
    p = plant.packed
    x0 = start.array
    effort = tracking = 0.0
    for first, last in grid.segments(max_steps):
        stages = grid.stage_times_of(first, last)
        u = excitation.evaluate(stages)
        steps = stages[::2]
        theta_ref = reference.angle(steps) if reference is not None else np.zeros(steps.size)
        states = np.empty(((last - first) // grid.stride + 1, 6))
        j1, j2 = _integrate(p, u, grid.step, x0, theta_ref, reference.scale if reference else 1.0, states,
                            grid.stride)
        t = np.arange(first // grid.stride, last // grid.stride + 1) * (grid.step * grid.stride)
        check_finite(states, t, j1, j2)
        # the segment's means weighted into the run's (the trapezoid integrals add up)
        effort = (effort * first + j1 * (last - first)) / last
        tracking = (tracking * first + j2 * (last - first)) / last
        v, f, torque = _muscle_outputs(p, states)
        keep = slice(0 if first == 0 else 1, None)
        yield Trajectory(
            t=t[keep], theta=states[keep, 0], omega=states[keep, 1],
            excitation=u[:: 2 * grid.stride][keep], activation=states[keep, 2:4], fiber_length=states[keep, 4:6],
            fiber_velocity=v[keep], tendon_force=f[keep], muscle_torque=torque[keep], effort=effort,
            theta_desired=reference.angle(t[keep]) if reference is not None else None,
            tracking=tracking if reference is not None else None,
        )
        x0 = states[-1]


def join(parts: list[Trajectory]) -> Trajectory:
    """One trajectory of consecutive segments (:func:`simulate_segments`)."""
    last = parts[-1]
    arrays = {f.name: np.concatenate([getattr(part, f.name) for part in parts])
              for f in dataclasses.fields(Trajectory) if isinstance(getattr(last, f.name), np.ndarray)}
    return Trajectory(**arrays, effort=last.effort, tracking=last.tracking)
