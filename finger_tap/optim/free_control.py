"""Free-control optimum of one task: collocation with mesh refinement, then replay by the simulator.

:func:`optimize_free` solves the Hermite-Simpson NLP (:mod:`finger_tap.optim.collocation`)
on uniform meshes of ``first``, 2 ``first``, 4 ``first``, ... intervals per period, each
warm-started from the previous optimum (IPOPT from a small barrier parameter:
:data:`~finger_tap.optim.collocation.WARM_START_OPTIONS`). Each mesh's control becomes a
:class:`~finger_tap.model.table_excitation.TableExcitation` (the excitation that makes
the model follow the collocation's activation rates, sampled ``samples_per_interval``
times per interval, quadratic in triples). Refinement ends when J changes by less than
``tolerance`` (relative) from the previous mesh *and* the collocation trajectory is
within ``theta_tolerance`` of the model's own solution for that table: the simulator
run at 1/:data:`FINE_STEP_DIVISOR` of its step (so the test is of the collocation, not
of the simulator's step). The result is finger_tap's own fixed-step simulator's replay
at its configured step: the replayed J is the result; the collocation's J and the
largest |theta| difference between the two trajectories say how far to trust it.

Transient problem: the replay is :meth:`~finger_tap.optim.task.Task.simulate` from the
task's start over its cycles. Periodic problem: one period from the orbit's own start
state (the orbit is only neutrally stable: replayed from the standard start, a(0) = u(0)
and static fibres, the finger does not reach it).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicHermiteSpline

from finger_tap.model import Plant, State, Trajectory, static_start
from finger_tap.model import layout as L
from finger_tap.model.table_excitation import TableExcitation
from finger_tap.optim.collocation import FreeProblem, MeshSolution, Transcription, implied_excitation
from finger_tap.optim.guess import feedforward_guess
from finger_tap.optim.task import Task

#: Samples of the feed-forward initial guess per period.
GUESS_SAMPLES = 400
#: The refinement's accuracy test replays at the simulator's step divided by this.
FINE_STEP_DIVISOR = 20


@dataclass(frozen=True)
class MeshSettings:
    """The mesh sequence and the table's resolution."""

    first: int = 50  #: intervals per period of the first mesh
    finest: int = 400  #: intervals per period of the finest mesh allowed
    tolerance: float = 1e-3  #: |J_k - J_{k-1}| / J_k below this ends the refinement ...
    theta_tolerance: float = 1e-3  #: ... with max |theta| difference to the fine-step replay below this, rad
    samples_per_interval: int = 8  #: table rows per mesh interval (even: quadratic triples)

    def __post_init__(self):
        if not (1 <= self.first <= self.finest):
            raise ValueError(f"need 1 <= first <= finest intervals per period, got {self.first}, {self.finest}")
        if self.samples_per_interval < 2 or self.samples_per_interval % 2:
            raise ValueError(f"samples_per_interval must be even and at least 2, got {self.samples_per_interval}")

    @classmethod
    def quick(cls) -> MeshSettings:
        """Coarse meshes for smoke runs and tests (25 and 50 intervals per period)."""
        return cls(first=25, finest=50)


@dataclass(frozen=True, eq=False)
class FreeSolution:
    """The replayed free-control optimum of one task and how it was found."""

    problem: FreeProblem  #: the task and its horizon
    excitation: TableExcitation  #: the table the simulator replayed
    mesh: MeshSolution  #: the last mesh's collocation solution
    replay: Trajectory = field(repr=False)  #: the simulator's run of ``excitation``
    meshes: tuple[MeshSolution, ...] = field(repr=False)  #: every mesh solved, coarse to fine
    theta_difference: float  #: rad, max |theta_replay - theta_collocation| over the replay's samples
    theta_difference_fine: float  #: rad, the same for the replay at 1/FINE_STEP_DIVISOR of the step
    mesh_converged: bool  #: the refinement test passed (False: it stopped at the finest mesh allowed)
    solve_seconds: float  #: wall time of the whole solve (all meshes, replay), s

    @property
    def cost(self) -> float:
        """The replayed J = mu J1 + (1 - mu) J2 (the result; ``mesh.J`` is the collocation's)."""
        return float(self.problem.task.cost(self.replay.effort, self.replay.tracking))

    def metrics(self) -> dict:
        """Plain numbers and strings for YAML/JSON (the table file's ``metrics``)."""
        last = self.mesh
        doc = {
            "J": self.cost, "J1": float(self.replay.effort), "J2": float(self.replay.tracking),
            "J_collocation": float(last.J), "max_theta_difference": float(self.theta_difference),
            "max_theta_difference_fine_step": float(self.theta_difference_fine),
            "ipopt_status": last.status, "mesh_converged": self.mesh_converged,
            "iterations": [m.iterations for m in self.meshes],
            "mesh": [m.intervals for m in self.meshes], "J_meshes": [float(m.J) for m in self.meshes],
            "scheme": "hermite-simpson", "periodic": self.excitation.periodic,
            "solve_seconds": float(self.solve_seconds),
        }
        if self.excitation.periodic:
            doc["start_state"] = [float(v) for v in last.x[0]]
        return doc


def fine_step(plant: Plant) -> Plant:
    """The same plant with the simulator's step divided by :data:`FINE_STEP_DIVISOR` (the accuracy reference)."""
    return plant.replace(**{"simulation.time_step": plant.simulation.time_step / FINE_STEP_DIVISOR})


def optimize_free(plant: Plant, task: Task, *, periodic: bool = False, settings: MeshSettings | None = None,
                  progress: Callable[[str], None] | None = None) -> FreeSolution:
    """Free-control optimum of ``task`` (over its cycles from its start, or one steady cycle if
    ``periodic``), replayed by the simulator."""
    settings = settings or MeshSettings()
    start = time.perf_counter()
    problem = FreeProblem(task, periodic)

    def say(message: str) -> None:
        if progress is not None:
            progress(f"{task.frequency:g} Hz{' periodic' if periodic else ''}: {message}")

    guess = _feedforward(plant, problem)
    fine = fine_step(plant)
    meshes: list[MeshSolution] = []
    per_period = settings.first
    while True:
        solution = Transcription(plant, problem, per_period * problem.periods, warm=bool(meshes)).solve(*guess)
        meshes.append(solution)
        excitation = _table(solution, plant, problem, settings.samples_per_interval)
        difference_fine = theta_difference(replay_solution(fine, problem, excitation, solution), solution)
        change = abs(solution.J - meshes[-2].J) / solution.J if len(meshes) > 1 else math.inf
        say(f"{solution.intervals} intervals: J = {solution.J:.6g} ({change:.1e} from the last mesh), "
            f"{solution.status}, {solution.iterations} iterations, {solution.seconds:.1f} s; max |theta "
            f"difference| to the fine-step replay {difference_fine:.1e} rad")
        converged = change < settings.tolerance and difference_fine < settings.theta_tolerance
        if converged or 2 * per_period > settings.finest:
            break
        guess = (solution.t, solution.x, solution.r)
        per_period *= 2
    replay = replay_solution(plant, problem, excitation, solution)
    result = FreeSolution(problem=problem, excitation=excitation, mesh=solution, replay=replay, meshes=tuple(meshes),
                          theta_difference=theta_difference(replay, solution),
                          theta_difference_fine=difference_fine, mesh_converged=converged,
                          solve_seconds=time.perf_counter() - start)
    say(f"replayed J = {result.cost:.6g} (collocation {solution.J:.6g}), max |theta difference| = "
        f"{result.theta_difference:.2e} rad, {result.solve_seconds:.1f} s")
    return result


def theta_difference(replay: Trajectory, solution: MeshSolution) -> float:
    """max |theta_replay - theta_collocation| (rad) over the replay's samples; the collocation's theta
    between its points is the cubic Hermite interpolant of theta and omega."""
    collocated = CubicHermiteSpline(solution.t, solution.x[:, 0], solution.x[:, 1])
    return float(np.abs(replay.theta - collocated(replay.t)).max())


def _table(solution: MeshSolution, plant: Plant, problem: FreeProblem, per_interval: int) -> TableExcitation:
    """The table excitation of a mesh solution (:func:`~finger_tap.optim.collocation.implied_excitation`)."""
    t, u = implied_excitation(solution, plant, per_interval)
    task = problem.task
    return TableExcitation(task.frequency, t, np.clip(u, 0.0, 1.0), task.amplitude, "quadratic",
                           problem.periodic).validated("free excitation")


def replay_solution(plant: Plant, problem: FreeProblem, excitation: TableExcitation,
                    solution: MeshSolution) -> Trajectory:
    """The simulator's run of a free excitation, scored on the task: its cycles from the task's start, or
    one period from the orbit's start state (periodic)."""
    if problem.periodic:
        return problem.task.simulate(plant, excitation, start=State(solution.x[0]), t_end=problem.horizon)
    return problem.task.simulate(plant, excitation)


def _feedforward(plant: Plant, problem: FreeProblem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Initial guess (t, x, r): theta = theta_d, a = the feed-forward excitation (inverse dynamics,
    :func:`~finger_tap.optim.guess.feedforward_guess`), fibres in static equilibrium, r = 0."""
    task = problem.task
    t = np.linspace(0.0, problem.horizon, GUESS_SAMPLES * problem.periods + 1)
    a = np.clip(feedforward_guess(plant, task).evaluate(t), plant.packed[L.A_MIN], 1.0)
    x = np.array([static_start(plant, q, w, a_k).array
                  for q, w, a_k in zip(task.desired_angle(t), task.desired_velocity(t), a, strict=True)])
    return t, x, np.zeros((t.size, 2))
