"""The parametrization comparison's typed records: study.json's ``parametrization`` entry, read with validation.

:class:`FreeRecord` is the free-control optimum of one sweep frequency (direct collocation,
replayed by the simulator), :class:`WarmStart` one Fourier solve started from the
projected free optimum alone; the Fourier-order study's optima are plain
:class:`~finger_tap.optim.records.CaseRecord` (their order is their coefficients' length).
:class:`ParametrizationResults` is the whole entry, written by
:mod:`finger_tap.optim.parametrization_study`. ``from_json`` checks every key and value
and raises :class:`~finger_tap.optim.records.StudyFileError` naming the first bad one.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

from finger_tap.optim.records import CaseRecord, StudyFileError, _fields_of, _mapping, _number

#: The free optimum's samples kept in study.json (for figures and the projection onto a Fourier basis).
WAVEFORM = ("t", "u_flexor", "u_extensor")


def order_of(record: CaseRecord) -> int:
    """The Fourier order K of a case record (2K + 1 coefficients per muscle)."""
    return (len(record.flexor) - 1) // 2


@dataclass(frozen=True)
class FreeRecord:
    """The free-control optimum of one frequency: 3 cycles from the task's start, as the Fourier cases.

    J, J1, J2 and rms_error_deg are the simulator's replay of the excitation table (over all
    cycles, as :class:`CaseRecord`); J_collocation is the NLP's own. max_u_* are the table's
    peaks over the whole horizon. ``ipopt_status`` is the last mesh's; ``mesh_converged`` says
    whether the refinement test passed (J within 0.1 % of the coarser mesh and the
    collocation within 1e-3 rad of the fine-step replay) or the finest mesh allowed ended it.
    ``t``, ``u_flexor``, ``u_extensor`` sample the excitation at the last mesh's nodes and
    midpoints (uniform; for figures and projection, not for replay: the table interpolates
    between denser samples).
    """

    frequency: float  #: Hz
    amplitude: float  #: rad
    J: float
    J1: float
    J2: float
    J_collocation: float
    max_u_flexor: float
    max_u_extensor: float
    rms_error_deg: float  #: deg
    max_theta_difference: float  #: rad, replay at the simulator's step against the collocation
    max_theta_difference_fine_step: float  #: rad, the same at 1/20 of the step
    intervals: int  #: the last mesh's intervals over the horizon
    iterations: int  #: IPOPT iterations over all meshes
    mesh_converged: bool
    ipopt_status: str
    solve_seconds: float  #: s, all meshes and the replays
    t: tuple[float, ...] = field(repr=False)  #: s
    u_flexor: tuple[float, ...] = field(repr=False)
    u_extensor: tuple[float, ...] = field(repr=False)

    #: The fields that are not numbers.
    _NOT_NUMBERS: ClassVar[tuple[str, ...]] = ("mesh_converged", "ipopt_status", *WAVEFORM)

    @property
    def max_u(self) -> float:
        """Largest excitation of either muscle over the horizon."""
        return max(self.max_u_flexor, self.max_u_extensor)

    @property
    def converged(self) -> bool:
        """IPOPT solved the last mesh and the mesh refinement test passed."""
        return self.ipopt_status == "Solve_Succeeded" and self.mesh_converged

    def to_json(self) -> dict[str, Any]:
        doc = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        for name in WAVEFORM:
            doc[name] = list(doc[name])
        return doc

    @classmethod
    def from_json(cls, doc: Any, where: str) -> FreeRecord:
        doc = _mapping(doc, where)
        values = _fields_of(cls, doc, where, skip=cls._NOT_NUMBERS)
        if not isinstance(doc.get("mesh_converged"), bool):
            raise StudyFileError(f"{where}.mesh_converged must be true or false")
        if not isinstance(doc.get("ipopt_status"), str):
            raise StudyFileError(f"{where}.ipopt_status must be a string")
        samples = [_numbers(doc.get(name), f"{where}.{name}") for name in WAVEFORM]
        if len({len(s) for s in samples}) != 1 or len(samples[0]) < 3:
            raise StudyFileError(f"{where}: {', '.join(WAVEFORM)} must be lists of one length, at least 3")
        return cls(**values, mesh_converged=doc["mesh_converged"], ipopt_status=doc["ipopt_status"],
                   **dict(zip(WAVEFORM, samples, strict=True)))


@dataclass(frozen=True)
class WarmStart:
    """One Fourier solve started from the projected free optimum alone (no feed-forward guess).

    ``J_projection`` is the projection's own J (after the repair onto the bounds), before
    any search, ``J_feedforward`` the feed-forward guess's (the usual solve's first
    candidate), ``case`` the optimum the solve reached from the projection.
    """

    frequency: float  #: Hz
    J_projection: float
    J_feedforward: float
    case: CaseRecord

    def to_json(self) -> dict[str, Any]:
        return {"frequency": self.frequency, "J_projection": self.J_projection, "J_feedforward": self.J_feedforward,
                "case": self.case.to_json()}

    @classmethod
    def from_json(cls, doc: Any, where: str) -> WarmStart:
        doc = _mapping(doc, where)
        values = _fields_of(cls, doc, where, skip=("case",))
        return cls(**values, case=CaseRecord.from_json(doc.get("case"), f"{where}.case"))


@dataclass
class ParametrizationResults:
    """study.json's ``parametrization`` entry: the plan it was run with and its three parts."""

    plan: dict[str, Any]
    free: list[FreeRecord] = field(default_factory=list)  #: by frequency
    orders: list[CaseRecord] = field(default_factory=list)  #: Fourier optima at other orders, by (f, K)
    warm_starts: list[WarmStart] = field(default_factory=list)  #: by frequency

    def free_at(self, frequency: float) -> FreeRecord | None:
        return next((r for r in self.free if math.isclose(r.frequency, frequency)), None)

    def order_at(self, frequency: float, order: int) -> CaseRecord | None:
        return next((r for r in self.orders if math.isclose(r.frequency, frequency) and order_of(r) == order), None)

    def warm_start_at(self, frequency: float) -> WarmStart | None:
        return next((w for w in self.warm_starts if math.isclose(w.frequency, frequency)), None)

    def add_free(self, record: FreeRecord) -> None:
        self.free = sorted([*self.free, record], key=lambda r: r.frequency)

    def add_order(self, record: CaseRecord) -> None:
        self.orders = sorted([*self.orders, record], key=lambda r: (r.frequency, order_of(r)))

    def add_warm_start(self, warm: WarmStart) -> None:
        self.warm_starts = sorted([*self.warm_starts, warm], key=lambda w: w.frequency)

    def to_json(self) -> dict[str, Any]:
        return {"plan": self.plan, "free": [r.to_json() for r in self.free],
                "orders": [r.to_json() for r in self.orders],
                "warm_starts": [w.to_json() for w in self.warm_starts]}

    @classmethod
    def from_json(cls, doc: Any, where: str) -> ParametrizationResults:
        doc = _mapping(doc, where)
        plan = dict(_mapping(doc.get("plan"), f"{where}.plan"))
        parts = {}
        for name, record in (("free", FreeRecord), ("orders", CaseRecord), ("warm_starts", WarmStart)):
            entries = doc.get(name, [])
            if not isinstance(entries, list):
                raise StudyFileError(f"{where}.{name} must be a list")
            parts[name] = [record.from_json(e, f"{where}.{name}[{i}]") for i, e in enumerate(entries)]
        return cls(plan, **parts)


def _numbers(values: Any, where: str) -> tuple[float, ...]:
    if not isinstance(values, list):
        raise StudyFileError(f"{where} must be a list of numbers")
    return tuple(_number(v, f"{where}[{i}]") for i, v in enumerate(values))
