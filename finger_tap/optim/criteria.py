"""Explicit criteria for the "maximum tapping frequency" of a sweep (MODEL.md section 8).

Each criterion maps a sweep (study.json records sorted by frequency) to a frequency in
Hz, or None when the sweep never meets it; each carries its own definition so the
report states exactly what was measured.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

#: An excitation at or above this counts as saturated (the optimizer drives it to 1 exactly).
SATURATION = 0.995
#: Tracking threshold: rms error at most this fraction of the amplitude.
TRACKING_FRACTION = 0.1


@dataclass(frozen=True)
class Criterion:
    """A named rule with its definition."""

    name: str
    definition: str
    rule: Callable[[Sequence[dict[str, Any]]], float | None]


def _last_before(records: Sequence[dict[str, Any]], fails: Callable[[dict[str, Any]], bool]) -> float | None:
    """The highest frequency below the first failing record (all lower ones passing); None if the first fails."""
    passing = None
    for r in records:
        if fails(r):
            break
        passing = r["frequency"]
    return passing


def unsaturated(records: Sequence[dict[str, Any]]) -> float | None:
    """Highest frequency up to which no excitation reaches SATURATION."""
    return _last_before(records, lambda r: max(r["max_u_flexor"], r["max_u_extensor"]) >= SATURATION)


def tracking(records: Sequence[dict[str, Any]]) -> float | None:
    """Highest frequency up to which the rms error stays within TRACKING_FRACTION of the amplitude."""
    return _last_before(records, lambda r: np.radians(r["rms_error_deg"]) > TRACKING_FRACTION * r["amplitude"])


def j2_knee(records: Sequence[dict[str, Any]]) -> float | None:
    """Where log10 J2 turns from decelerating to accelerating growth: the end of its flattest segment.

    The segment (between neighbouring sweep frequencies) of smallest slope, among those a
    segment follows, must be followed by a steeper one; None otherwise.
    """
    if len(records) < 3:
        return None
    f = np.array([r["frequency"] for r in records])
    y = np.log10(np.maximum([r["J2"] for r in records], 1e-300))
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


def max_tapping_frequency(sweep: Sequence[dict[str, Any]], small_amplitude: Sequence[dict[str, Any]]
                          ) -> dict[str, dict[str, Any]]:
    """``{criterion: {definition, value, value_small_amplitude, *_at_sweep_end}}`` (Hz, None if never met).

    ``at_sweep_end`` is True when the value is the sweep's last frequency, i.e. the limit
    lies at or beyond it (a lower bound, not a measurement).
    """
    table = {}
    for c in CRITERIA:
        entry: dict[str, Any] = {"definition": c.definition}
        for suffix, records in (("", sweep), ("_small_amplitude", small_amplitude)):
            value = c.rule(records)
            entry[f"value{suffix}"] = value
            entry[f"at_sweep_end{suffix}"] = bool(records) and value == records[-1]["frequency"]
        table[c.name] = entry
    return table
