"""Explicit criteria for the "maximum tapping frequency" of a sweep (MODEL.md section 8).

Each criterion maps a sweep (case records sorted by frequency) to a frequency in Hz, or
None when the sweep never meets it; each carries its own definition so the report
states exactly what was measured.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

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


def j2_knee(records: Sequence[CaseRecord]) -> float | None:
    """Where log10 J2 turns from decelerating to accelerating growth: the end of its flattest segment.

    The segment (between neighbouring sweep frequencies) of smallest slope, among those a
    segment follows, must be followed by a steeper one; None otherwise.
    """
    if len(records) < 3:
        return None
    f = np.array([r.frequency for r in records])
    y = np.log10(np.maximum([r.J2 for r in records], 1e-300))
    slope = np.diff(y) / np.diff(f)
    i = int(np.argmin(slope[:-1]))
    return float(f[i + 1]) if slope[i + 1] > slope[i] else None


CRITERIA = (
    Criterion("unsaturated_excitation",
              f"highest frequency up to which max u of both muscles stays below {SATURATION:g}", unsaturated),
    Criterion("tracking_error",
              f"highest frequency up to which the rms tracking error is at most {TRACKING_FRACTION:.0%} of the "
              "amplitude", tracking),
    Criterion("j2_knee", "knee of J2: the frequency where the growth of log10 J2 against frequency stops "
              "slowing and starts speeding up (end of its flattest segment)", j2_knee),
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
