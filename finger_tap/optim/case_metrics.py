"""What the study records about one optimized case (:class:`~finger_tap.optim.records.CaseRecord`), and the solve
back from its record."""

from __future__ import annotations

import math

import numpy as np

from finger_tap.model import Excitation, Plant, Trajectory
from finger_tap.optim.records import CaseRecord
from finger_tap.optim.solve import Solution
from finger_tap.optim.task import Task

#: Output spacing of the re-simulation, per period.
SAMPLES_PER_PERIOD = 400


def last_period(trajectory: Trajectory, frequency: float) -> np.ndarray:
    """Boolean mask of the samples in the last period (steady state), inclusive of its ends."""
    return trajectory.t >= trajectory.t[-1] - 1.0 / frequency - 1e-12


def resimulate(plant: Plant, task: Task, excitation: Excitation) -> Trajectory:
    """The task's run of an excitation, sampled SAMPLES_PER_PERIOD times per period."""
    return task.simulate(plant, excitation, dt_out=1.0 / (task.frequency * SAMPLES_PER_PERIOD))


def case_record(plant: Plant, task: Task, solution: Solution, *, mass_scale: float,
                specific_tension: float) -> CaseRecord:
    """The study's record of one solved case (the measures are those of :class:`CaseRecord`)."""
    trajectory = resimulate(plant, task, solution.excitation)
    last = last_period(trajectory, task.frequency)
    error = trajectory.theta - trajectory.theta_desired
    bounds = solution.excitation.bounds()
    theta = trajectory.theta[last]
    return CaseRecord(
        frequency=float(task.frequency), amplitude=float(task.amplitude), mass_scale=float(mass_scale),
        specific_tension=float(specific_tension), J=solution.J, J1=solution.J1, J2=solution.J2,
        tracking_share=(1.0 - task.effort_weight) * solution.J2 / solution.J if solution.J > 0 else 0.0,
        max_u_flexor=float(bounds[0, 1]), max_u_extensor=float(bounds[1, 1]),
        mean_a_flexor=float(trajectory.activation[last, 0].mean()),
        mean_a_extensor=float(trajectory.activation[last, 1].mean()),
        max_fiber_speed=float(np.abs(trajectory.fiber_velocity[last]).max()),
        rms_error_deg=math.degrees(float(np.sqrt(np.mean(error**2)))),
        amplitude_ratio=float((theta.max() - theta.min()) / (2.0 * task.amplitude)),
        constraint_violation=solution.constraint_violation, solve_seconds=solution.solve_seconds,
        starts=solution.starts, J_spread=solution.J_spread,
        flexor=tuple(float(v) for v in solution.excitation.flexor),
        extensor=tuple(float(v) for v in solution.excitation.extensor),
        start_costs=tuple(float(J) for J in solution.start_costs),
        start_optima=tuple(tuple(float(v) for v in x) for x in solution.start_optima),
    )


def recorded_solution(record: CaseRecord) -> Solution | None:
    """The solve a record keeps, as :func:`~finger_tap.optim.optimize` returned it (its optimum and each start's),
    for a later stage to start from; None for a record without its starts' optima (files written before them).

    ``simulations`` is 0: the record does not keep it.
    """
    if not record.start_optima:
        return None
    return Solution(excitation=record.excitation(), J=record.J, J1=record.J1, J2=record.J2, starts=record.starts,
                    J_spread=record.J_spread, constraint_violation=record.constraint_violation,
                    solve_seconds=record.solve_seconds, start_costs=record.start_costs,
                    start_optima=tuple(np.array(x) for x in record.start_optima))
