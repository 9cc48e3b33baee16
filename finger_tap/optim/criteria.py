"""Explicit criteria for the "maximum tapping frequency" of a sweep (MODEL.md section 8).

Each criterion maps a sweep (case records sorted by frequency) to a frequency in Hz, or
None when the sweep never meets it; each carries its own definition so the report
states exactly what was measured.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

from finger_tap.optim.records import CaseRecord, CriterionValue

#: An excitation at or above this counts as saturated (the optimizer drives it to 1 exactly).
SATURATION = 0.995
#: Tracking threshold: rms error at most this fraction of the amplitude.
TRACKING_FRACTION = 0.1


@dataclass(frozen=True)
class Criterion:
    """A named rule with its definition."""

    name: str
    definition: str
    rule: Callable[[Sequence[CaseRecord]], float | None]


def _last_before(records: Sequence[CaseRecord], fails: Callable[[CaseRecord], bool]) -> float | None:
    """The highest frequency below the first failing record (all lower ones passing); None if the first fails."""
    passing = None
    for r in records:
        if fails(r):
            break
        passing = r.frequency
    return passing


def saturated(u: float) -> bool:
    """Whether an excitation peak ``u`` counts as saturated (at or above :data:`SATURATION`)."""
    return u >= SATURATION


def unsaturated(records: Sequence[CaseRecord]) -> float | None:
    """Highest frequency up to which no excitation reaches SATURATION."""
    return _last_before(records, lambda r: saturated(r.max_u))


def tracking(records: Sequence[CaseRecord]) -> float | None:
    """Highest frequency up to which the rms error stays within TRACKING_FRACTION of the amplitude."""
    return _last_before(records, lambda r: np.radians(r.rms_error_deg) > TRACKING_FRACTION * r.amplitude)


#: One-sided level of the knee's tests and two-sided level of its interval.
KNEE_LEVEL = 0.05
#: Step of the knee frequencies tried, Hz.
KNEE_STEP = 0.01


@dataclass(frozen=True)
class HingeFit:
    """log10 J2 against frequency fitted by two lines meeting at ``knee`` (least squares).

    y = y0 + slope (f - knee) + slope_change max(0, f - knee); slopes in log10 J2 per Hz,
    ``slope_change_se`` the standard error of ``slope_change`` from the residuals (``dof``
    degrees of freedom), ``rss`` the residual sum of squares.
    """

    knee: float  #: Hz
    slope: float  #: per Hz, below the knee
    slope_change: float  #: per Hz, added above the knee
    slope_change_se: float  #: per Hz
    rss: float
    dof: int

    def steeper(self, level: float = KNEE_LEVEL) -> bool:
        """Whether the slope above the knee exceeds the one below (one-sided t test at ``level``)."""
        t = stats.t.ppf(1 - level, self.dof)
        return self.slope_change > t * self.slope_change_se


@dataclass(frozen=True)
class KneeEstimate:
    """The knee of log10 J2 with the ends of its confidence interval (Hz) and the fit at the knee."""

    knee: float  #: Hz
    low: float  #: Hz
    high: float  #: Hz
    fit: HingeFit


def log_j2(records: Sequence[CaseRecord]) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies (Hz) and log10 J2 of a sweep."""
    return (np.array([r.frequency for r in records], dtype=float),
            np.log10(np.maximum([r.J2 for r in records], 1e-300)))


def _hinge_basis(f: np.ndarray, knees: np.ndarray) -> np.ndarray:
    """The hinge's basis (1, f - knee, max(0, f - knee)) at each knee: shape (knees, points, 3)."""
    shift = f[None, :] - knees[:, None]
    return np.stack([np.ones_like(shift), shift, np.maximum(0.0, shift)], axis=-1)


def _residuals(f: np.ndarray, y: np.ndarray, knees: np.ndarray) -> np.ndarray:
    """Residual sum of squares of the hinge fit at each knee."""
    basis = _hinge_basis(f, knees)
    coef = np.linalg.solve(np.einsum("kni,knj->kij", basis, basis), np.einsum("kni,n->ki", basis, y)[..., None])[..., 0]
    return np.sum((y[None, :] - np.einsum("kni,ki->kn", basis, coef)) ** 2, axis=1)


def hinge_fit(f: np.ndarray, y: np.ndarray, knee: float, knee_fitted: bool = False) -> HingeFit:
    """Least-squares fit of two lines meeting at ``knee`` (Hz) to ``y`` against ``f`` (Hz).

    ``knee_fitted``: the knee was chosen from the same data, which costs a degree of freedom.
    """
    basis = _hinge_basis(f, np.array([knee]))[0]
    coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
    rss = float(np.sum((y - basis @ coef) ** 2))
    dof = len(f) - 3 - int(knee_fitted)
    covariance = rss / dof * np.linalg.pinv(basis.T @ basis)
    return HingeFit(knee, float(coef[1]), float(coef[2]), float(np.sqrt(max(covariance[2, 2], 0.0))), rss, dof)


def j2_knee_estimate(records: Sequence[CaseRecord], level: float = KNEE_LEVEL) -> KneeEstimate | None:
    """The knee of log10 J2 (MODEL.md section 8, "a change in the slope"), or None where the sweep shows none.

    Knees are tried every :data:`KNEE_STEP` Hz with at least two sweep frequencies on each
    side; the knee is the one of least residual sum of squares, its interval the knees whose
    residuals stay within the F(1, n - 4) bound at ``level`` of it (profile likelihood). A
    knee is reported only when the slope above it is significantly steeper (t test at
    ``level``, on n - 4 degrees of freedom for the fitted knee) and its interval lies
    inside the sweep, so noise, a dip, or a sweep ending at the knee give None.
    """
    if len(records) < 5:
        return None
    f, y = log_j2(records)
    knees = np.round(np.arange(f[1], f[-2] + KNEE_STEP / 2, KNEE_STEP), 9)  # exact sweep frequencies among them
    rss = _residuals(f, y, knees)
    best = hinge_fit(f, y, float(knees[np.argmin(rss)]), knee_fitted=True)
    if not best.steeper(level):
        return None
    # the bound on the grid's own residuals, so the best knee is always inside (an exact fit's refitted residual
    # came out below its grid value by rounding, and left the interval empty)
    inside = knees[rss <= rss.min() * (1 + stats.f.ppf(1 - level, 1, best.dof) / best.dof)]
    low, high = float(inside.min()), float(inside.max())
    if low <= knees[0] or high >= knees[-1]:
        return None
    return KneeEstimate(best.knee, low, high, best)


def j2_knee(records: Sequence[CaseRecord]) -> float | None:
    """The knee of log10 J2 (Hz) by :func:`j2_knee_estimate`, None where the sweep shows none."""
    estimate = j2_knee_estimate(records)
    return None if estimate is None else estimate.knee


CRITERIA = (
    Criterion("unsaturated_excitation",
              f"highest frequency up to which max u of both muscles stays below {SATURATION:g}", unsaturated),
    Criterion("tracking_error",
              f"highest frequency up to which the rms tracking error is at most {TRACKING_FRACTION:.0%} of the "
              "amplitude", tracking),
    Criterion("j2_knee", "knee of J2: the break of a two-line least-squares fit of log10 J2 against frequency, "
              f"reported where the upper line is steeper (one-sided t test at {KNEE_LEVEL:g}) and the break's "
              f"{1 - KNEE_LEVEL:.0%} interval lies inside the sweep", j2_knee),
)


def max_tapping_frequency(sweep: Sequence[CaseRecord], small_amplitude: Sequence[CaseRecord]
                          ) -> dict[str, CriterionValue]:
    """Every criterion on the main and the small-amplitude sweep (Hz, None if never met).

    ``at_sweep_end`` is True when the value is the sweep's last frequency, i.e. the limit
    lies at or beyond it (a lower bound, not a measurement).
    """
    table = {}
    for c in CRITERIA:
        value, small = c.rule(sweep), c.rule(small_amplitude)
        table[c.name] = CriterionValue(
            c.definition, value, small,
            at_sweep_end=bool(sweep) and value == sweep[-1].frequency,
            at_sweep_end_small_amplitude=bool(small_amplitude) and small == small_amplitude[-1].frequency)
    return table
