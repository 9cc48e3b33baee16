"""Locating one subject's maximum tapping frequency: bracketing, then bisection on frequency.

The criterion is the study's headline (:func:`finger_tap.optim.criteria.saturated`): the highest
frequency before the first muscle saturates. A probe solves the optimal control problem at one
frequency and reports the largest excitation of either muscle. Bracketing steps from ``start``:
upward by ``step`` while no probe saturates (jumping ahead to the last whole step before the
frequency where the line through the two highest unsaturated probes reaches max u = SATURATION), downward by
doubling steps while every probe saturates. Bisection then halves the bracket until it is at
most ``tolerance`` wide: with ``step`` = ``tolerance`` x 2^k that is k solves. The result is the
bracket's lower end (a frequency solved and found unsaturated) and its upper end (solved and
saturated). It assumes one crossing (max u rising with frequency, as it does below saturation);
where the solver's optima make it cross twice, bisection finds one of the crossings.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from finger_tap.optim.criteria import SATURATION, saturated


@dataclass(frozen=True)
class SearchSettings:
    """Where and how finely to look, Hz."""

    start: float = 6.0  #: first frequency solved (near the paper's subject)
    step: float = 0.4  #: bracketing step: 0.05 x 2^3, so a one-step bracket takes 3 bisections
    lowest: float = 1.0  #: below this the subject is reported as censored below
    highest: float = 15.0  #: above this, censored above
    tolerance: float = 0.05  #: final bracket width

    @classmethod
    def quick(cls) -> SearchSettings:
        """CI and smoke runs: 0.25 Hz (one-step brackets of 1 Hz take 2 bisections)."""
        return cls(step=1.0, tolerance=0.25)


@dataclass(frozen=True)
class Probe:
    """One solved frequency and the largest excitation of either muscle at its optimum."""

    frequency: float  #: Hz
    max_u: float

    @property
    def saturated(self) -> bool:
        return saturated(self.max_u)


@dataclass(frozen=True)
class Limit:
    """Where the subject's excitations first saturate."""

    f_max: float | None  #: Hz, highest unsaturated probe below ``f_saturated``; None if even ``lowest`` saturates
    f_saturated: float | None  #: Hz, lowest saturated probe; None if no probe up to ``highest`` saturates
    censored: str | None  #: "below" (saturated at ``lowest``), "above" (unsaturated at ``highest``), or None
    probes: tuple[Probe, ...]  #: in solving order


def _crossing(probes: list[Probe], below: float) -> float | None:
    """Where the line through the two highest unsaturated probes up to ``below`` reaches SATURATION."""
    unsaturated = sorted((p for p in probes if not p.saturated and p.frequency <= below), key=lambda p: p.frequency)
    if len(unsaturated) < 2:
        return None
    a, b = unsaturated[-2:]
    slope = (b.max_u - a.max_u) / (b.frequency - a.frequency)
    return b.frequency + (SATURATION - b.max_u) / slope if slope > 0 else None


def _rounded(frequency: float) -> float:
    """To the micro-hertz, so that stepped and halved frequencies read as written (6.3, not 6.300000000000001)."""
    return round(frequency, 6)


def _next(probes: list[Probe], low: Probe | None, high: Probe | None, s: SearchSettings) -> float | None:
    """The next frequency to solve, or None when the search is done."""
    if low is not None and high is not None:
        width = high.frequency - low.frequency
        return None if width <= s.tolerance * (1 + 1e-9) else _rounded(low.frequency + width / 2)
    if high is None:  # nothing saturated yet: step up
        if low.frequency >= s.highest:
            return None
        steps = 1
        ahead = _crossing(probes, low.frequency)
        if ahead is not None:  # to the last whole step before the predicted crossing: the next one brackets it
            steps = max(1, math.floor((ahead - low.frequency) / s.step))
        return min(_rounded(low.frequency + steps * s.step), s.highest)
    if high.frequency <= s.lowest:  # everything saturated so far: step down, doubling
        return None
    return max(_rounded(high.frequency - s.step * 2 ** (len(probes) - 1)), s.lowest)


def locate(probe: Callable[[float], Probe], settings: SearchSettings) -> Limit:
    """Bracket and bisect the first saturation of ``probe`` (one optimal-control solve per call)."""
    probes: list[Probe] = []
    low = high = None
    frequency: float | None = min(max(settings.start, settings.lowest), settings.highest)
    while frequency is not None:
        p = probe(frequency)
        probes.append(p)
        if p.saturated:
            high = p if high is None or p.frequency < high.frequency else high
        elif high is None or p.frequency < high.frequency:
            low = p if low is None or p.frequency > low.frequency else low
        frequency = _next(probes, low, high, settings)
    censored = "below" if low is None else "above" if high is None else None
    return Limit(None if low is None else low.frequency, None if high is None else high.frequency, censored,
                 tuple(probes))
