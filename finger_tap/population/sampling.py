"""The subjects of a population: SALib's design for the chosen method, one row per subject.

``morris`` (the default, screening): ``samples`` = r trajectories of D + 1 subjects each on a
4-level grid, the r chosen from 10 r candidates for spread (Campolongo et al. 2007, by Ruano
et al. 2012's local optimization); ``sobol``: Saltelli's extension of the Sobol' sequence,
``samples`` = N (a power of 2), N (D + 2) subjects, first and total indices; ``lhs``: ``samples``
subjects by Latin hypercube, for the distribution and rank correlations only. The same seed gives
the same design.
"""

from __future__ import annotations

import hashlib
import warnings
from dataclasses import dataclass

import numpy as np

from finger_tap.errors import InputError
from finger_tap.population.space import ParameterSpace

METHODS = ("morris", "sobol", "lhs")
#: Grid levels of the Morris design (SALib's default; even, as Morris 1991 requires).
MORRIS_LEVELS = 4
#: Candidate trajectories per chosen one, for Campolongo's spread optimization.
MORRIS_CANDIDATES = 10
#: The default ``samples`` of each method.
DEFAULT_SAMPLES = {"morris": 10, "sobol": 64, "lhs": 100}


@dataclass(frozen=True)
class Design:
    """How the subjects were sampled, and the sample itself (rows: subjects, columns: the space's parameters)."""

    method: str
    samples: int  #: SALib's N: trajectories (morris), base sample (sobol), subjects (lhs)
    seed: int
    matrix: np.ndarray  #: (subjects, D), each parameter in its own unit

    @property
    def subjects(self) -> int:
        return int(self.matrix.shape[0])

    def digest(self) -> str:
        """SHA-256 of the sample: a resumed run must have drawn exactly the same subjects."""
        return hashlib.sha256(np.ascontiguousarray(self.matrix, dtype="<f8").tobytes()).hexdigest()


def subjects_of(method: str, samples: int, dimensions: int) -> int:
    """How many subjects a design has."""
    return {"morris": samples * (dimensions + 1), "sobol": samples * (dimensions + 2), "lhs": samples}[method]


def design(space: ParameterSpace, method: str, samples: int, seed: int) -> Design:
    """SALib's sample of ``space`` for ``method``; bad ``method``/``samples`` are an :class:`InputError`."""
    from SALib.sample import latin, morris, sobol

    if method not in METHODS:
        raise InputError(f"--method must be one of {', '.join(METHODS)}, got {method!r}")
    if samples < 2:
        raise InputError(f"--samples must be at least 2, got {samples}")
    if method == "sobol" and samples & (samples - 1):
        raise InputError(f"--samples must be a power of 2 for sobol (Saltelli's sequence), got {samples}")
    if seed < 0:
        raise InputError(f"--seed must be a non-negative integer, got {seed}")
    problem = space.salib_problem()
    if method == "morris":
        matrix = morris.sample(problem, MORRIS_CANDIDATES * samples, num_levels=MORRIS_LEVELS,
                               optimal_trajectories=samples, local_optimization=True, seed=seed)
    elif method == "sobol":
        with warnings.catch_warnings():  # SALib warns on every scrambled sequence, whatever N
            warnings.simplefilter("ignore", UserWarning)
            matrix = sobol.sample(problem, samples, calc_second_order=False, seed=seed)
    else:
        matrix = latin.sample(problem, samples, seed=seed)
    return Design(method, samples, seed, np.asarray(matrix, dtype=float))
