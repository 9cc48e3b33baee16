"""The steady-state part of the study, as study.json keeps it: one record per frequency, validated on reading.

A :class:`SteadyRecord` sets the periodic optimum of one frequency (:mod:`finger_tap.optim.periodic`)
beside the transient (3-cycle) optimum it started from: their costs, the cycle the transient optimum
settles on when played on, the Floquet multipliers of both cycles, saturation, and the tracking
RMS of 60 s of open-loop play of each, per 1 s window. :class:`SteadyResults` is study.json's
``steady`` entry: the plan it was run with and the records, in frequency order.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from finger_tap.contract import STATE_NAMES
from finger_tap.model import Excitation, State
from finger_tap.optim.records import StudyFileError, _fields_of, _mapping, _number

#: Fields stored as lists of numbers (the rest are single numbers).
SERIES = ("moduli", "transient_rms_deg", "periodic_rms_deg", "flexor", "extensor", "start")


@dataclass(frozen=True)
class SteadyRecord:
    """The periodic optimum of one frequency and the transient optimum beside it (see the module docstring).

    J's are mu J1 + (1 - mu) J2: the periodic ones over its steady cycle, ``transient_*`` over three
    cycles from theta_d(0), ``settled_cost`` over the steady cycle the transient optimum settles on
    (``settled_multiplier`` its largest |Floquet multiplier|; both 0 if it settles on no cycle).
    ``*_rms_deg`` are the tracking RMS (deg) of 60 s of open-loop play, per 1 s window: the
    transient optimum from the task's start, the periodic one from its start state.
    """

    frequency: float  #: Hz
    amplitude: float  #: rad
    J: float
    J1: float
    J2: float
    transient_cost: float
    transient_effort: float
    transient_tracking: float
    settled_cost: float
    settled_multiplier: float
    largest_multiplier: float  #: of the periodic optimum's cycle
    recovery_time: float  #: s, -T / ln |multiplier| (0 if not stable)
    max_u_flexor: float  #: over the period, fine grid
    max_u_extensor: float
    periodicity_error: float  #: max |x(T) - x(0)| / scale
    solve_seconds: float  #: s, wall time of both stages on the machine that ran the study
    moduli: tuple[float, ...] = field(repr=False)  #: |multiplier|, all six, decreasing
    transient_rms_deg: tuple[float, ...] = field(repr=False)
    periodic_rms_deg: tuple[float, ...] = field(repr=False)
    flexor: tuple[float, ...] = field(repr=False)  #: paper form
    extensor: tuple[float, ...] = field(repr=False)
    start: tuple[float, ...] = field(repr=False)  #: the cycle's state at phase 0, STATE_NAMES order

    @property
    def max_u(self) -> float:
        """Largest excitation of either muscle over the period."""
        return max(self.max_u_flexor, self.max_u_extensor)

    @property
    def stable(self) -> bool:
        """Whether the periodic optimum's rhythm recovers from small perturbations without feedback."""
        return self.largest_multiplier < 1.0

    def excitation(self) -> Excitation:
        """The periodic optimum (frequency and amplitude set)."""
        return Excitation(self.frequency, np.asarray(self.flexor), np.asarray(self.extensor), self.amplitude)

    def start_state(self) -> State:
        """The cycle's start state."""
        return State(np.asarray(self.start))

    def to_json(self) -> dict[str, Any]:
        """The study.json entry."""
        return {f.name: list(v) if f.name in SERIES else v
                for f in dataclasses.fields(self) for v in (getattr(self, f.name),)}

    @classmethod
    def from_json(cls, doc: Any, where: str) -> SteadyRecord:
        """A study.json entry, every field checked."""
        doc = _mapping(doc, where)
        values = _fields_of(cls, doc, where, skip=SERIES)
        for name in SERIES:
            series = doc.get(name)
            if not isinstance(series, list) or not series:
                raise StudyFileError(f"{where}.{name} must be a list of numbers")
            values[name] = tuple(_number(v, f"{where}.{name}") for v in series)
        if len(values["start"]) != len(STATE_NAMES):
            raise StudyFileError(f"{where}.start must hold the {len(STATE_NAMES)} states {', '.join(STATE_NAMES)}")
        return cls(**values)


@dataclass
class SteadyResults:
    """study.json's ``steady`` entry: the plan and the records, by frequency."""

    plan: dict[str, Any]
    records: list[SteadyRecord] = field(default_factory=list)

    def add(self, record: SteadyRecord) -> None:
        """Add a finished frequency, kept in frequency order."""
        self.records.append(record)
        self.records.sort(key=lambda r: r.frequency)

    def to_json(self) -> dict[str, Any]:
        return {"plan": self.plan, "records": [r.to_json() for r in self.records]}

    @classmethod
    def from_json(cls, doc: Any, where: str) -> SteadyResults:
        doc = _mapping(doc, where)
        records = doc.get("records", [])
        if not isinstance(records, list):
            raise StudyFileError(f"{where}.records must be a list")
        plan = _mapping(doc.get("plan"), f"{where}.plan")
        return cls(dict(plan), [SteadyRecord.from_json(r, f"{where}.records[{i}]") for i, r in enumerate(records)])
