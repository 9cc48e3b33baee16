"""Free-control collocation at 2, 4, 6, 7 Hz: IPOPT status, meshes, time, J (collocation, replayed), theta gap, peak u.

Targets (issue 15): "Solve_Succeeded" at each frequency in at most 20 s each; replayed J at
6 Hz at most 7.0e-3 (OpenSim Moco's, replayed through OpenSim); at no frequency above the
Fourier optimum (the default solve, seed 0, run here). Then the periodic problem (one steady
cycle) at the same frequencies. Timings are wall-clock and include whatever else runs on the
machine: the 1-minute load average is printed before and after.
"""

from __future__ import annotations

import os

import numpy as np

from finger_tap.model import Plant, default_plant
from finger_tap.optim import default_task, optimize
from finger_tap.optim.free_control import FreeSolution, fine_step, optimize_free, replay_solution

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


def transient() -> dict[float, float]:
    """The 3-cycle problem from the fixed start; returns the replayed J per frequency."""
    print(f"transient problem (3 cycles from the fixed start), {_load()}")
    print(HEADER)
    print("|" + "---|" * HEADER.count(" | ") + "---|")
    replayed = {}
    for f in FREQUENCIES:
        s = optimize_free(PLANT, default_task().replace(frequency=f))
        replayed[f] = s.cost
        print(_row(PLANT, s), flush=True)
    print(f"[{_load()}; targets: Solve_Succeeded, <= 20 s each, 6 Hz J replayed <= 7.0e-3]")
    return replayed


def periodic() -> None:
    print(f"\nperiodic problem (one steady cycle, start free; replayed from the orbit's start), {_load()}")
    print(HEADER)
    print("|" + "---|" * HEADER.count(" | ") + "---|")
    for f in FREQUENCIES:
        print(_row(PLANT, optimize_free(PLANT, default_task().replace(frequency=f), periodic=True)), flush=True)
    print(f"[{_load()}]")


def against_fourier(replayed: dict[float, float]) -> None:
    print(f"\nagainst the Fourier optimum (default solve, seed 0), {_load()}")
    print("| f (Hz) | J Fourier | J free (replayed) | free / Fourier |\n|---|---|---|---|")
    for f, free in replayed.items():
        fourier = optimize(PLANT, default_task().replace(frequency=f)).J
        print(f"| {f:g} | {fourier:.5g} | {free:.5g} | {free / fourier:.3f} |", flush=True)
    print(f"[{_load()}; target: free <= Fourier at every frequency]")


def main() -> None:
    replayed = transient()
    periodic()
    against_fourier(replayed)


if __name__ == "__main__":
    main()
