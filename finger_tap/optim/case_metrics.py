"""What the study records about one optimized case (the keys of results/study.json)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from finger_tap.model import Excitation, Parameters, Trajectory, simulate
from finger_tap.optim.solve import Solution

#: Output spacing of the re-simulation, per period.
SAMPLES_PER_PERIOD = 400


def last_period(trajectory: Trajectory, frequency: float) -> np.ndarray:
    """Boolean mask of the samples in the last period (steady state), inclusive of its ends."""
    return trajectory.t >= trajectory.t[-1] - 1.0 / frequency - 1e-12


def resimulate(params: Parameters, excitation: Excitation) -> Trajectory:
    """The trajectory of an excitation, sampled SAMPLES_PER_PERIOD times per period."""
    return simulate(params, excitation, dt_out=1.0 / (params.task.frequency * SAMPLES_PER_PERIOD))


def case_record(params: Parameters, solution: Solution, *, mass_scale: float, specific_tension: float
                ) -> dict[str, Any]:
    """The study.json entry of one solved case.

    J, J1, J2, rms_error_deg are over all N cycles (as J); max_fiber_speed (m/s, largest
    |v_ce| of either muscle), mean activations and amplitude_ratio (peak-to-peak theta
    over 2 A) are over the last period, when the start-up transient has passed;
    max_u_* are over the period, on the fine check grid.
    """
    task = params.task
    trajectory = resimulate(params, solution.excitation)
    last = last_period(trajectory, task.frequency)
    error = trajectory.theta - trajectory.theta_desired
    bounds = solution.excitation.bounds()
    theta = trajectory.theta[last]
    mu = task.effort_weight
    return {
        "frequency": float(task.frequency),
        "amplitude": float(task.amplitude),
        "mass_scale": float(mass_scale),
        "specific_tension": float(specific_tension),
        "J": solution.J,
        "J1": solution.J1,
        "J2": solution.J2,
        "tracking_share": (1.0 - mu) * solution.J2 / solution.J if solution.J > 0 else 0.0,
        "max_u_flexor": float(bounds[0, 1]),
        "max_u_extensor": float(bounds[1, 1]),
        "mean_a_flexor": float(trajectory.activation[last, 0].mean()),
        "mean_a_extensor": float(trajectory.activation[last, 1].mean()),
        "max_fiber_speed": float(np.abs(trajectory.fiber_velocity[last]).max()),
        "rms_error_deg": math.degrees(float(np.sqrt(np.mean(error**2)))),
        "amplitude_ratio": float((theta.max() - theta.min()) / (2.0 * task.amplitude)),
        "constraint_violation": solution.constraint_violation,
        "solve_seconds": solution.solve_seconds,
        "starts": solution.starts,
        "J_spread": solution.J_spread,
        "coefficients": {
            "flexor": [float(v) for v in solution.excitation.flexor],
            "extensor": [float(v) for v in solution.excitation.extensor],
        },
    }


def record_excitation(record: dict[str, Any]) -> Excitation:
    """The excitation stored in a study.json entry."""
    c = record["coefficients"]
    return Excitation(record["frequency"], np.asarray(c["flexor"]), np.asarray(c["extensor"]), record["amplitude"])
