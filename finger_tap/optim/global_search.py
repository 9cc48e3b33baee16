"""Global stage: CMA-ES (``cma``) over offset, gain and delay of each muscle's excitation waveform.

The paper used a genetic algorithm to find the start for SQP. The inverse-dynamics
guess has the right waveforms but open loop its small torque errors drift the
finger over three cycles; what the global stage must find is each muscle's mean
level, amplitude and timing. CMA-ES, the well-kept evolutionary method for
continuous variables, searches those six numbers

    u_m(t) -> mean_m + offset_m + gain_m (u_m(t - delay_m tau_d) - mean_m),

applied exactly in the linear form (a delay rotates harmonic n by 2 pi n delay),
each candidate repaired onto a_min <= u <= 1 (:func:`repair`) and penalized by how far
the repair moved it. Every generation is one simulator batch. (CMA-ES directly on
the 30 coefficients made no progress within the same budget: see docs/OPTIMIZATION.md.)
"""

from __future__ import annotations

from collections.abc import Callable

import cma
import numpy as np

from finger_tap.optim.feasibility import repair
from finger_tap.optim.objective import Objective

#: Start and step of (offset, gain, delay) per muscle: offset in excitation units, delay in periods.
START = np.array([0.0, 1.0, 0.0, 0.0, 1.0, 0.0])
STEP = 0.05
#: Weight of the squared repair distance (coefficients) added to J.
PENALTY = 1.0


def shaped(linear: np.ndarray, shape: np.ndarray) -> np.ndarray:
    """(B, 2, 2K + 1) coefficients of (2, 2K + 1) ``linear`` with (B, 6) offsets, gains and delays applied."""
    shape = np.atleast_2d(shape)
    k = (linear.shape[-1] - 1) // 2
    out = np.empty((shape.shape[0], 2, linear.shape[-1]))
    harmonics = np.arange(1, k + 1)
    for m in range(2):
        offset, gain, delay = shape[:, 3 * m], shape[:, 3 * m + 1], shape[:, 3 * m + 2]
        phi = 2.0 * np.pi * harmonics[None, :] * delay[:, None]
        alpha, beta = linear[m, 1 : k + 1], linear[m, k + 1 :]
        out[:, m, 0] = linear[m, 0] + 2.0 * offset
        out[:, m, 1 : k + 1] = gain[:, None] * (alpha * np.cos(phi) - beta * np.sin(phi))
        out[:, m, k + 1 :] = gain[:, None] * (alpha * np.sin(phi) + beta * np.cos(phi))
    return out


def cma_search(objective: Objective, origin: np.ndarray, *, evaluations: int, seed: int,
               report: Callable[[str], None] | None = None) -> list[tuple[float, np.ndarray]]:
    """CMA-ES on the shape of ``origin`` (30,); (J, feasible x) of each generation's best, best first.

    ``evaluations`` simulations at most; ``seed`` fixes the sampling.
    """
    order = objective.task.fourier_order
    linear = np.asarray(origin, dtype=float).reshape(2, -1)
    es = cma.CMAEvolutionStrategy(START, STEP, {
        "seed": seed + 1,  # cma reads 0 as "seed from the clock"
        "verbose": -9,
        "maxfevals": evaluations,
    })
    best: list[tuple[float, np.ndarray]] = []
    generation = 0
    while not es.stop():
        shape = np.asarray(es.ask())
        x = shaped(linear, shape)
        feasible = repair(x, order, objective.lower)
        J = objective.costs(feasible.reshape(len(shape), -1))
        penalty = PENALTY * np.sum((x - feasible) ** 2, axis=(1, 2))
        es.tell(list(shape), list(J + penalty))
        i = int(np.argmin(J + penalty))
        best.append((float(J[i]), feasible[i].ravel()))
        generation += 1
        if report is not None and generation % 10 == 0:
            report(f"CMA-ES generation {generation}: best J = {min(b[0] for b in best):.6g}")
    best.sort(key=lambda item: item[0])
    return best
