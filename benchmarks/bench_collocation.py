"""Free-control collocation at 2, 4, 6, 7 Hz: IPOPT status, meshes, time, J (collocation, replayed), theta gap, peak u.

Targets (issue 15): "Solve_Succeeded" at each frequency in at most 20 s each; replayed J at
6 Hz at most 7.0e-3 (OpenSim Moco's, replayed through OpenSim); at no frequency above the
Fourier optimum (the default solve, seed 0, run here). Then the periodic problem (one steady
cycle) at the same frequencies, and the Fourier solve at the default budget started from the
projected free optimum alone (the study measures it with the quick budget). Timings are
wall-clock and include whatever else runs on the machine: the 1-minute load average is
printed before and after.
"""

from __future__ import annotations

import os

import numpy as np

from finger_tap.model import Plant, default_plant
from finger_tap.optim import Solution, default_task, optimize
from finger_tap.optim.free_control import FreeSolution, fine_step, optimize_free, replay_solution
from finger_tap.optim.guess import feedforward_guess
from finger_tap.optim.parametrization_study import fourier_projection, free_record

FREQUENCIES = (2.0, 4.0, 6.0, 7.0)
PLANT = default_plant()
HEADER = ("| f (Hz) | IPOPT status (last mesh) | mesh (intervals) | iterations | wall (s) | J collocation | "
          "J replayed | max abs dtheta (rad) | ... at step / 20 | simulator's own step error (rad) | "
          "peak u flexor | peak u extensor |")


def _row(plant: Plant, s: FreeSolution) -> str:
    """One table row; the simulator's step error is max |theta| between its replays at its step and at 1/20 of it."""
    m = s.metrics()
    peak = s.excitation.u.max(axis=0)
    reference = replay_solution(fine_step(plant), s.problem, s.excitation, s.mesh)
    step_error = np.abs(np.interp(s.replay.t, reference.t, reference.theta) - s.replay.theta).max()
    return (f"| {s.problem.task.frequency:g} | {m['ipopt_status']} | {', '.join(map(str, m['mesh']))} | "
            f"{', '.join(map(str, m['iterations']))} | {m['solve_seconds']:.1f} | {m['J_collocation']:.5g} | "
            f"{m['J']:.5g} | {m['max_theta_difference']:.1e} | {m['max_theta_difference_fine_step']:.1e} | "
            f"{step_error:.1e} | {peak[0]:.3f} | {peak[1]:.3f} |")


def _load() -> str:
    return f"load average {os.getloadavg()[0]:.2f}"


def transient() -> dict[float, FreeSolution]:
    """The 3-cycle problem from the fixed start; returns the solutions per frequency."""
    print(f"transient problem (3 cycles from the fixed start), {_load()}")
    print(HEADER)
    print("|" + "---|" * HEADER.count(" | ") + "---|")
    solutions = {}
    for f in FREQUENCIES:
        solutions[f] = optimize_free(PLANT, default_task().replace(frequency=f))
        print(_row(PLANT, solutions[f]), flush=True)
    print(f"[{_load()}; targets: Solve_Succeeded, <= 20 s each, 6 Hz J replayed <= 7.0e-3]")
    return solutions


def periodic() -> None:
    print(f"\nperiodic problem (one steady cycle, start free; replayed from the orbit's start), {_load()}")
    print(HEADER)
    print("|" + "---|" * HEADER.count(" | ") + "---|")
    for f in FREQUENCIES:
        print(_row(PLANT, optimize_free(PLANT, default_task().replace(frequency=f), periodic=True)), flush=True)
    print(f"[{_load()}]")


def against_fourier(free: dict[float, FreeSolution]) -> dict[float, Solution]:
    """The default Fourier solve at each frequency against the free optimum; returns the Fourier solutions."""
    print(f"\nagainst the Fourier optimum (default solve, seed 0), {_load()}")
    print("| f (Hz) | J Fourier | J free (replayed) | free / Fourier |\n|---|---|---|---|")
    solutions = {}
    for f, s in free.items():
        solutions[f] = optimize(PLANT, default_task().replace(frequency=f))
        print(f"| {f:g} | {solutions[f].J:.5g} | {s.cost:.5g} | {s.cost / solutions[f].J:.3f} |", flush=True)
    print(f"[{_load()}; target: free <= Fourier at every frequency]")
    return solutions


def warm_starts(free: dict[float, FreeSolution], fourier: dict[float, Solution]) -> None:
    """The default Fourier solve from the projected free optimum alone (no feed-forward guess)."""
    print(f"\nthe Fourier solve (default budget, seed 0) from the projected free optimum alone, {_load()}")
    print("| f (Hz) | J feed-forward guess | J projection | J from the projection | J default solve | wall (s) |\n"
          "|---|---|---|---|---|---|")
    for f in FREQUENCIES[1:]:
        task = default_task().replace(frequency=f)
        projection = fourier_projection(free_record(free[f]), task)
        guess = feedforward_guess(PLANT, task)
        J_guess, J_projection = (task.cost(r.effort, r.tracking)
                                 for r in (task.simulate(PLANT, e) for e in (guess, projection)))
        warm = optimize(PLANT, task, initial=projection, feedforward=False)
        print(f"| {f:g} | {J_guess:.4g} | {J_projection:.4g} | {warm.J:.5g} | {fourier[f].J:.5g} | "
              f"{warm.solve_seconds:.1f} |", flush=True)
    print(f"[{_load()}]")


def main() -> None:
    free = transient()
    periodic()
    warm_starts(free, against_fourier(free))


if __name__ == "__main__":
    main()
