"""Hermite-Simpson direct collocation of the tapping problem with free excitations, solved by IPOPT.

One mesh, one NLP: the horizon [0, T] is cut into N equal intervals of h = T / N; the
decision variables are the six states at the 2N + 1 nodes and midpoints (separated
Hermite-Simpson) and the two activation rates at the N + 1 nodes. Per interval k, with
f the model's state rates (:mod:`finger_tap.optim.thelen_casadi`):

    x_{k+1} - x_k - h/6 (f_k + 4 f_m + f_{k+1}) = 0          (Simpson quadrature)
    x_m - (x_k + x_{k+1})/2 - h/8 (f_k - f_{k+1}) = 0        (cubic Hermite midpoint)

**Controls.** The model's activation rate r(u, a) = (u - a) / tau(u, a) switches its
time constant at u = a, so it has a kink there; optima sit on it wherever a muscle
rests at a = u = a_min (IPOPT then stalls with dual infeasibility of order one: measured
at 6 Hz, J converged to 7 digits after 100 iterations, dual infeasibility still 1 after
500). For each a in [a_min, 1], r is continuous and strictly increasing in u and maps
u in [a_min, 1] onto [r(a_min, a), r(1, a)], two smooth branches. So the NLP's control
is r itself, bounded by ``activation_rate(a_min, a) <= r <= activation_rate(1, a)``
(the mirrored model function), and u is recovered afterwards by inverting r(u, a)
(:func:`excitation_of_rate`). This is exact, not a smoothing: the same trajectories,
with the kink outside the NLP. a(0) = u(0) becomes r(0) = 0.

The rate is linear in each interval (its midpoint value the mean of the ends): with a
free midpoint value the optimum chattered node against midpoint (J does not contain u,
so the problem has singular arcs), and between the three points where its bounds are
imposed the rate's quadratic asked for u from -0.19 to 1.08 (6 Hz, 150 intervals): clipped,
the replay's J was 0.0155 against the collocation's 0.0069. With r linear, a is exactly
quadratic in each interval; between the points u can leave [a_min, 1] only as far as the
rate bounds curve along a (the replay clips that).

Excitations in [a_min, 1], not [0, 1]: the model clamps u to [a_min, 1] wherever it
is used, so u in [0, a_min] acts exactly as a_min; nothing is lost. With a(0) = u(0)
and u >= a_min the activations stay in [a_min, 1], so that bound on a is also exact.

The excitation a solution implies, u = a + tau(a, r) r along that linear r and quadratic
a, is sampled for the replay by :func:`implied_excitation`. J1 and J2 use Simpson's rule.

Transient problem: theta(0) = 0, omega(0) = 2 pi f A, a(0) = u(0), each fibre in
static equilibrium (f_t = a f_l + f_pe) at t = 0, over ``cycles`` periods. Periodic
problem: one period, all six states and both excitations equal at 0 and T, start free.

Scaling (every variable and defect about O(1)): theta in units of A, omega of 2 pi f A,
fibre lengths as (l_ce - L_opt) / (eps0 l_s) (the tendon stretch at F_max, 6 mm: the
fibre moves by millimetres about 178 mm), activations as they are, activation rates
in units of 1 / t_act; each defect in its state's unit; J times :data:`OBJECTIVE_SCALE`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from finger_tap.model import Plant
from finger_tap.model import layout as L
from finger_tap.optim import thelen_casadi as S
from finger_tap.optim.task import Task

#: J (1e-4 to 1e-2) is multiplied by this in the NLP, so IPOPT's absolute tolerances are relative to about J.
OBJECTIVE_SCALE = 1e3
#: Fibre lengths are bounded to this band of L_opt (a guard for IPOPT's trial points, never active).
FIBER_BAND = (0.5, 1.5)
#: IPOPT: exact Hessian (CasADi AD), MUMPS (sequential), adaptive barrier (the monotone rule
#: started at mu = 0.1 let the bound barriers, on ~4000 bounded variables, dominate J: measured at
#: 6 Hz, 500 iterations stuck at mu = 0.1), no bound relaxation (keeps a and r strictly inside
#: their bounds, where the model's clamps are the identity). MUMPS's workspace at 100 % more than its
#: estimate instead of IPOPT's 1000 %: the same factorizations, without the system time of mapping the larger
#: one afresh for each (0.2-0.5 s of a 600-interval solve; IPOPT enlarges it if a factorization needs more).
#: Its error tolerance 1e-6 (on the NLP with J times OBJECTIVE_SCALE): at IPOPT's 1e-8 the warm-started finer
#: meshes spent up to 79 iterations where 13-25 reach the tolerance, and the replayed J of the study's 12 free
#: optima moved by -0.70 % to +0.090 % (docs/COLLOCATION.md, "IPOPT's tolerance"), every mesh Solve_Succeeded.
IPOPT_OPTIONS = {
    "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
    "ipopt.linear_solver": "mumps", "ipopt.hessian_approximation": "exact",
    "ipopt.mu_strategy": "adaptive", "ipopt.bound_relax_factor": 0.0,
    "ipopt.tol": 1e-6, "ipopt.max_iter": 1000, "ipopt.mumps_mem_percent": 100,
}
#: ... from a guess that is an optimum already (a coarser mesh's): the monotone barrier rule from a small
#: barrier parameter, the start pushed barely inside its bounds. The cold start's adaptive rule from
#: mu = 0.1 first moves a good start back toward the central path (J from 15.07 to 24.3 in two
#: iterations, 7.5 Hz); warm, the 12 free solves of the study took 30.6 s instead of 39.1 s, their J
#: -1.27 % to +0.055 % (docs/COLLOCATION.md, "Warm-started finer meshes").
WARM_START_OPTIONS = {**IPOPT_OPTIONS, "ipopt.mu_strategy": "monotone", "ipopt.mu_init": 1e-6,
                      "ipopt.bound_push": 1e-8, "ipopt.bound_frac": 1e-8}


@dataclass(frozen=True)
class FreeProblem:
    """The task as the free-control transcription poses it: one steady period, or the task's cycles
    from its fixed start (:meth:`~finger_tap.optim.task.Task.start_state`)."""

    task: Task
    periodic: bool  #: one steady period (True) or ``task.cycles`` periods from the fixed start

    @property
    def periods(self) -> int:
        """Periods in the horizon: one (periodic) or ``task.cycles``."""
        return 1 if self.periodic else self.task.cycles

    @property
    def horizon(self) -> float:
        """T, s."""
        return self.periods / self.task.frequency


@dataclass(frozen=True, eq=False)
class MeshSolution:
    """IPOPT's result on one mesh; arrays at the 2N + 1 nodes and midpoints (even rows are nodes)."""

    intervals: int  #: N
    t: np.ndarray  #: s, (2N + 1,)
    x: np.ndarray  #: states (2N + 1, 6), SI (theta rad, omega rad/s, a, a, l_ce m, l_ce m)
    r: np.ndarray  #: activation rates da/dt (2N + 1, 2), 1/s
    u: np.ndarray  #: excitations (2N + 1, 2) recovered from r and a, flexor, extensor
    J: float  #: mu J1 + (1 - mu) J2 by Simpson's rule
    J1: float
    J2: float
    status: str  #: IPOPT's return status, e.g. "Solve_Succeeded"
    iterations: int
    seconds: float  #: wall time of the IPOPT call, s


def excitation_of_rate(r: np.ndarray, a: np.ndarray, t_act: float, t_deact: float) -> np.ndarray:
    """The excitation u with (u - a) / tau(u, a) = r: the inverse of the activation rate (a in [a_min, 1]).

    u = a + r t1 (0.5 + 1.5 a) for r > 0 (activating), a + r t2 / (0.5 + 1.5 a) otherwise.
    """
    a_hat = 0.5 + 1.5 * a
    return a + np.where(r > 0.0, r * t_act * a_hat, r * t_deact / a_hat)


def _scales(p: np.ndarray, task: Task) -> tuple[np.ndarray, np.ndarray]:
    """(offset, unit) of the six states: x = offset + unit * z."""
    eps0 = p[L.EPS0]
    offset = np.array([0.0, 0.0, 0.0, 0.0, p[L.FLEXOR + L.L_OPT], p[L.EXTENSOR + L.L_OPT]])
    unit = np.array([
        task.amplitude, 2.0 * math.pi * task.frequency * task.amplitude, 1.0, 1.0,
        eps0 * p[L.FLEXOR + L.L_SLACK], eps0 * p[L.EXTENSOR + L.L_SLACK],
    ])
    return offset, unit


class Transcription:
    """The Hermite-Simpson NLP of one task on one uniform mesh of N intervals, with its IPOPT solver."""

    def __init__(self, plant: Plant, problem: FreeProblem, intervals: int, *, warm: bool = False):
        """The NLP on ``intervals`` intervals; ``warm``: its solves start from an optimum (of a coarser mesh),
        with :data:`WARM_START_OPTIONS`."""
        self.plant = plant
        self.problem = problem
        self.intervals = intervals
        task = problem.task
        n = self.points = 2 * intervals + 1
        T = problem.horizon
        h = T / intervals
        self.t = np.linspace(0.0, T, n)
        pv = [float(v) for v in plant.packed]  # plain floats: constants folded into the graph
        offset, unit = self.offset, self.unit = _scales(plant.packed, task)
        self.rate_unit = 1.0 / pv[L.T_ACT]

        Z = ca.MX.sym("z", 6, n)  # scaled states
        Rn = ca.MX.sym("r", 2, intervals + 1)  # scaled activation rates at the nodes
        R = ca.MX.zeros(2, n)  # ... linear in each interval: the midpoint rate is the mean of the nodes'
        R[:, 0::2] = Rn
        R[:, 1::2] = 0.5 * (Rn[:, :-1] + Rn[:, 1:])
        X = ca.repmat(ca.DM(offset), 1, n) + ca.mtimes(ca.diag(ca.DM(unit)), Z)  # SI states
        F = ca.mtimes(ca.diag(ca.DM(1.0 / unit)), S.rates_function(pv).map(n)(X, self.rate_unit * R))
        Zk, Zm, Zk1 = Z[:, 0:-1:2], Z[:, 1::2], Z[:, 2::2]
        Fk, Fm, Fk1 = F[:, 0:-1:2], F[:, 1::2], F[:, 2::2]
        equalities = [
            ca.vec(Zk1 - Zk - h / 6.0 * (Fk + 4.0 * Fm + Fk1)),
            ca.vec(Zm - 0.5 * (Zk + Zk1) - h / 8.0 * (Fk - Fk1)),
        ]
        if problem.periodic:
            equalities += [Z[:, -1] - Z[:, 0], R[:, -1] - R[:, 0]]
        else:
            x0 = X[:, 0]
            equalities += [R[:, 0]]  # a(0) = u(0)
            equalities += [
                S.static_residual(x0[2 + m], x0[4 + m], S.musculotendon_length(x0[0], pv, base), pv, base)
                for m, base in enumerate((L.FLEXOR, L.EXTENSOR))
            ]
        # r between the rates of the extreme excitations, in units of 1 / t_act
        a_sym = ca.SX.sym("a")
        bounds = ca.Function("rate_bounds", [a_sym], [ca.vertcat(
            S.activation_rate(pv[L.A_MIN], a_sym, pv[L.T_ACT], pv[L.T_DEACT], pv[L.A_MIN]),
            S.activation_rate(1.0, a_sym, pv[L.T_ACT], pv[L.T_DEACT], pv[L.A_MIN]),
        ) / self.rate_unit]).map(2 * n)
        lo_hi = bounds(ca.reshape(X[2:4, :], 1, 2 * n))
        Rrow = ca.reshape(R, 1, 2 * n)
        inequalities = [ca.vec(Rrow - lo_hi[0, :]), ca.vec(lo_hi[1, :] - Rrow)]  # >= 0
        g = ca.vertcat(*equalities, *inequalities)
        n_eq = sum(e.numel() for e in equalities)
        self.lbg = np.zeros(g.numel())
        self.ubg = np.concatenate([np.zeros(n_eq), np.full(g.numel() - n_eq, np.inf)])

        theta_d = task.desired_angle(self.t)
        weights = np.zeros(n)  # Simpson's rule over [0, T], divided by T
        weights[0:-1:2] += 1.0
        weights[2::2] += 1.0
        weights[1::2] += 4.0
        weights *= h / 6.0 / T
        J1 = ca.mtimes(X[2, :] ** 2 + X[3, :] ** 2, ca.DM(weights))
        J2 = ca.mtimes(((X[0, :] - ca.DM(theta_d).T) / task.amplitude) ** 2, ca.DM(weights))
        J = task.cost(J1, J2)

        a_min = pv[L.A_MIN]
        lbz = np.full((6, n), -np.inf)
        ubz = np.full((6, n), np.inf)
        lbz[2:4], ubz[2:4] = a_min, 1.0
        for row, base in ((4, L.FLEXOR), (5, L.EXTENSOR)):
            l_opt = pv[base + L.L_OPT]
            lbz[row] = (FIBER_BAND[0] * l_opt - offset[row]) / unit[row]
            ubz[row] = (FIBER_BAND[1] * l_opt - offset[row]) / unit[row]
        if not problem.periodic:  # theta(0) = theta_d(0), omega(0) = theta_d'(0)
            lbz[0, 0] = ubz[0, 0] = float(task.desired_angle(0.0)) / unit[0]
            lbz[1, 0] = ubz[1, 0] = float(task.desired_velocity(0.0)) / unit[1]
        self.lbw = np.concatenate([lbz.ravel(order="F"), np.full(2 * (intervals + 1), -np.inf)])
        self.ubw = np.concatenate([ubz.ravel(order="F"), np.full(2 * (intervals + 1), np.inf)])

        w = ca.vertcat(ca.vec(Z), ca.vec(Rn))
        self.rates = ca.Function("rates", [w], [R])
        self.solver = ca.nlpsol("collocation", "ipopt", {"x": w, "f": OBJECTIVE_SCALE * J, "g": g},
                                 WARM_START_OPTIONS if warm else IPOPT_OPTIONS)
        self.costs = ca.Function("costs", [w], [J, J1, J2])

    def solve(self, guess_t: np.ndarray, guess_x: np.ndarray, guess_r: np.ndarray) -> MeshSolution:
        """Solve from a guess, linearly interpolated onto the mesh: states (m, 6) and activation rates
        (m, 2, 1/s) at times ``guess_t`` (m,), SI units."""
        n = self.points
        gx = np.column_stack([np.interp(self.t, guess_t, guess_x[:, i]) for i in range(6)])
        gr = np.column_stack([np.interp(self.t, guess_t, guess_r[:, i]) for i in range(2)])
        w0 = np.concatenate([((gx - self.offset) / self.unit).ravel(), (gr[::2] / self.rate_unit).ravel()])
        start = time.perf_counter()
        result = self.solver(x0=np.clip(w0, self.lbw, self.ubw), lbx=self.lbw, ubx=self.ubw,
                             lbg=self.lbg, ubg=self.ubg)
        seconds = time.perf_counter() - start
        stats = self.solver.stats()
        w = np.asarray(result["x"]).ravel()
        x = self.offset + self.unit * w[: 6 * n].reshape(n, 6)
        r = self.rate_unit * np.asarray(self.rates(w)).T
        J, J1, J2 = (float(v) for v in self.costs(w))
        p = self.plant.packed
        u = excitation_of_rate(r, x[:, 2:4], p[L.T_ACT], p[L.T_DEACT])
        return MeshSolution(
            intervals=self.intervals, t=self.t, x=x, r=r, u=u, J=J, J1=J1, J2=J2,
            status=str(stats["return_status"]), iterations=int(stats["iter_count"]), seconds=seconds,
        )


def implied_excitation(solution: MeshSolution, plant: Plant, per_interval: int) -> tuple[np.ndarray, np.ndarray]:
    """Times (m,) and excitations (m, 2) of the solution's control, ``per_interval`` samples per interval.

    In each interval r is linear and a its exact integral, a quadratic; the excitation
    that makes the model follow them is u = a + tau(a, r) r (:func:`excitation_of_rate`).
    """
    p = plant.packed
    s = np.arange(per_interval) / per_interval
    nodes = solution.t[::2]
    h = nodes[1] - nodes[0]
    r0, r1 = solution.r[0:-1:2], solution.r[2::2]
    a0 = solution.x[0:-1:2, 2:4]
    ss = s[None, :, None]
    r = r0[:, None, :] + (r1 - r0)[:, None, :] * ss
    a = a0[:, None, :] + h * (r0[:, None, :] * ss + 0.5 * (r1 - r0)[:, None, :] * ss * ss)
    t = (nodes[:-1, None] + h * s[None, :]).ravel()
    u = excitation_of_rate(r, a, p[L.T_ACT], p[L.T_DEACT]).reshape(-1, 2)
    a_end = solution.x[-1, 2:4]
    u_end = excitation_of_rate(solution.r[-1], a_end, p[L.T_ACT], p[L.T_DEACT])
    return np.append(t, nodes[-1]), np.vstack([u, u_end])
