"""The bound 0 <= u <= 1 on a time grid: constraint matrix, violation check and affine repair.

u is linear in the linear-form coefficients, u(t_j) = B(t_j) c, so the bound is a
set of linear inequalities on a grid over one period (the series is periodic).
The model clamps u to [a_min, 1] wherever it is used, so u below a_min acts exactly
as a_min: J is flat there and its gradient zero, and a muscle whose excitation sank
below a_min could never be recruited again (the trap that left the flexor silent at
2.5 Hz with 1.2 deg error). The global stage and the local stage's first phase
therefore keep u >= a_min (``lower``); the last phase relaxes it to u >= 0.
Coefficient arrays here are (..., 2, 2K + 1), rows flexor and extensor.
"""

from __future__ import annotations

import time
from functools import lru_cache

import numpy as np

from finger_tap.model.excitation import fourier_basis

#: Constraint samples per period per coefficient of the series: 150 per period at K = 7,
#: ten per period of the highest harmonic (4 per coefficient was measured slower and
#: worse: SLSQP's steps then overshoot between samples and need extra exchange rounds).
GRID_PER_COEFFICIENT = 10
#: Samples of the fine check grid per constraint sample (1500 per period at K = 7).
FINE_FACTOR = 10


@lru_cache(maxsize=16)  # read-only, built once per order (a re-plan needs both grids every call)
def period_grid(order: int, factor: int = 1) -> np.ndarray:
    """Normalized basis matrix on ``factor * GRID_PER_COEFFICIENT * (2K + 1)`` points of one period.

    The frequency is 1 Hz; u is periodic, so sampling t / tau_d in [0, 1) covers every frequency.
    """
    n = factor * GRID_PER_COEFFICIENT * (2 * order + 1)
    basis = fourier_basis(1.0, np.arange(n) / n, order)
    basis.setflags(write=False)
    return basis


def bound_violation(linear: np.ndarray, basis: np.ndarray) -> float:
    """Largest excursion of any muscle's u below 0 or above 1 on the grid of ``basis`` (0 if feasible)."""
    u = np.asarray(linear, dtype=float).reshape(-1, basis.shape[1]) @ basis.T
    return float(max(0.0, -u.min(), u.max() - 1.0))


def repair(linear: np.ndarray, order: int, lower: float = 0.0) -> np.ndarray:
    """Coefficients mapped affinely, per muscle, so u stays in [lower, 1] on the fine grid.

    Each muscle's range [lo, hi] is mapped onto [max(lo, lower), min(hi, 1)]:
    a feasible muscle is unchanged; otherwise the oscillating part is scaled down and
    the mean shifted, which keeps the waveform's shape. Works on (..., 2, 2K + 1).
    """
    linear = np.array(linear, dtype=float)
    basis = period_grid(order, FINE_FACTOR)
    u = np.einsum("sk,...k->...s", basis, linear)
    lo, hi = u.min(axis=-1), u.max(axis=-1)
    new_lo = np.clip(lo, lower, 1.0)
    new_hi = np.clip(hi, new_lo, 1.0)
    span = hi - lo
    scale = np.where(span > 1e-12, (new_hi - new_lo) / np.where(span > 1e-12, span, 1.0), 0.0)
    mean = 0.5 * linear[..., 0]
    linear[..., 1:] *= scale[..., None]
    linear[..., 0] = 2.0 * (new_lo + (mean - lo) * scale)
    return linear


@lru_cache(maxsize=16)  # read-only, built once per order (a re-plan needs both grids every call)
def constraint_matrix(order: int, factor: int = 1) -> np.ndarray:
    """(2 M, 2 (2K + 1)) matrix G with u = G x for both muscles on the period grid (block diagonal)."""
    basis = period_grid(order, factor)
    zero = np.zeros_like(basis)
    matrix = np.block([[basis, zero], [zero, basis]])
    matrix.setflags(write=False)
    return matrix


def least_distance(G: np.ndarray, h: np.ndarray) -> np.ndarray | None:
    """The shortest w with G w >= h (least-distance programming, Lawson and Hanson ch. 23, via NNLS).

    None if the constraints are inconsistent.
    """
    from scipy.optimize import nnls

    m, n = G.shape
    if m == 0 or np.all(h <= 0.0):
        return np.zeros(n)
    E = np.vstack([G.T, h[None, :]])
    f = np.zeros(n + 1)
    f[-1] = 1.0
    v, _ = nnls(E, f, maxiter=max(100, 10 * m))
    residual = E @ v - f
    if abs(residual[-1]) < 1e-12:
        return None
    return -residual[:n] / residual[-1]


def _extrema(u: np.ndarray, rows: np.ndarray, minima: bool) -> np.ndarray:
    """The rows of the boolean mask ``rows`` where u, both muscles' periodic grids in time order (the rows of
    :func:`constraint_matrix`), has a local minimum (``minima``) or maximum in time."""
    v = (u if minima else -u).reshape(2, -1)
    extreme = (v <= np.roll(v, 1, axis=1)) & (v <= np.roll(v, -1, axis=1))
    return np.flatnonzero(extreme.ravel() & rows)


def project(x: np.ndarray, metric: np.ndarray, check: np.ndarray, lower: float,
            margin: float = 1e-11, give_up: float | None = None) -> np.ndarray | None:
    """The point nearest x with lower <= u <= 1 on the grid of ``check`` (u = check @ x, the rows of
    :func:`constraint_matrix`), in a metric.

    Distance |M^-1 (x' - x)| for the columns of ``metric`` M, i.e. x' = x + M w with w
    shortest (M = the Gauss-Newton scaling S makes this the feasible point that costs least
    J to first order). Bounds are tightened by ``margin``; None if infeasible, or if a pass is still
    to run at ``give_up`` (a ``time.perf_counter()`` value, if given: a re-plan's deadline).

    Exact, unlike :func:`repair` (which rescales the whole waveform): the least-distance problem
    is solved on the grid's local extrema near or past a bound, and on those of any row still
    violated after it, until none is; the nearest point of a relaxation that satisfies every row
    is the nearest point of all of them. (Every row near a bound, thousands on the fine grid of a re-plan
    whose SLSQP step overshot, took NNLS 50-370 ms; the extrema are tens.)
    """
    x = np.asarray(x, dtype=float).ravel()
    u = check @ x
    lo, hi = lower + margin, 1.0 - margin
    if u.min() >= lo and u.max() <= hi:
        return x
    CM = check @ metric
    rows_lo, rows_hi = _extrema(u, u < lo + 1e-3, True), _extrema(u, u > hi - 1e-3, False)
    for _ in range(64):  # each pass adds at least one row
        if give_up is not None and time.perf_counter() >= give_up:
            return None
        G = np.vstack([CM[rows_lo], -CM[rows_hi]])
        h = np.concatenate([lo - u[rows_lo], u[rows_hi] - hi])
        w = least_distance(G, h)
        if w is None:
            return None
        new = x + metric @ w
        v = check @ new
        more_lo = np.setdiff1d(_extrema(v, v < lo - 1e-13, True), rows_lo)
        more_hi = np.setdiff1d(_extrema(v, v > hi + 1e-13, False), rows_hi)
        if more_lo.size == 0 and more_hi.size == 0:
            return new
        rows_lo, rows_hi = np.union1d(rows_lo, more_lo), np.union1d(rows_hi, more_hi)
    return None
