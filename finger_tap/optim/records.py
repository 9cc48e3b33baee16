"""The study's typed records and its ``study.json`` document: read (validated), written atomically, backed up.

:class:`CaseRecord` is one solved case, :class:`ResponseSummary` one operating point of
the activation frequency response, :class:`CriterionValue` one maximum-frequency
criterion; :class:`StudyResults` the whole document. ``from_json`` checks every key and
value of a file and raises :class:`StudyFileError` naming the first bad one, so a damaged
or foreign file is one clear error, never a traceback nor a silent restart.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from finger_tap.errors import InputError
from finger_tap.model import Excitation
from finger_tap.model.yaml_file import finite_number

if TYPE_CHECKING:
    from finger_tap.optim.parametrization_records import ParametrizationResults
    from finger_tap.optim.steady_records import SteadyResults

#: The case groups of the study, in the order study.json and the report list them.
GROUPS = ("sweep", "mass_50", "small_amplitude", "specific_tension")


class StudyFileError(InputError):
    """study.json is unreadable, damaged or not a finger_tap study; the message names the file and field."""


def _number(value: Any, where: str) -> float:
    return finite_number(value, where, StudyFileError)


def _optional_number(value: Any, where: str) -> float | None:
    return None if value is None else _number(value, where)


def _mapping(value: Any, where: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise StudyFileError(f"{where} must be a mapping, got {type(value).__name__}")
    return value


def _fields_of(cls: type, doc: Mapping[str, Any], where: str, skip: Sequence[str] = ()) -> dict[str, Any]:
    """The numeric fields of dataclass ``cls`` read from ``doc`` (each required, finite)."""
    values = {}
    for f in dataclasses.fields(cls):
        if f.name in skip:
            continue
        if f.name not in doc:
            raise StudyFileError(f"{where}: missing '{f.name}'")
        value = _number(doc[f.name], f"{where}.{f.name}")
        values[f.name] = int(value) if f.type in ("int", int) else value
    return values


@dataclass(frozen=True)
class CaseRecord:
    """One solved case: its task and scalings, costs and the measures of its optimum (paper-form coefficients).

    J, J1, J2, rms_error_deg are over all N cycles (as J); max_fiber_speed (m/s, largest
    |v_ce| of either muscle), mean activations and amplitude_ratio (peak-to-peak theta over
    2 A) over the last period; max_u_* over the period on the fine check grid.
    """

    frequency: float  #: Hz
    amplitude: float  #: rad
    mass_scale: float
    specific_tension: float  #: N/cm^2
    J: float
    J1: float
    J2: float
    tracking_share: float  #: (1 - mu) J2 / J
    max_u_flexor: float
    max_u_extensor: float
    mean_a_flexor: float
    mean_a_extensor: float
    max_fiber_speed: float  #: m/s
    rms_error_deg: float  #: deg
    amplitude_ratio: float
    constraint_violation: float
    solve_seconds: float  #: s, wall time on the machine that ran the study
    starts: int
    J_spread: float
    flexor: tuple[float, ...] = field(repr=False)  #: paper form [A0, A1..AK, B1..BK]
    extensor: tuple[float, ...] = field(repr=False)
    #: J reached from each start of the solve (empty in files written before they were kept)
    start_costs: tuple[float, ...] = field(default=(), repr=False)
    #: each start's optimum as ``start_costs``: the linear form of both muscles, flexor first (2 (2K + 1) values)
    start_optima: tuple[tuple[float, ...], ...] = field(default=(), repr=False)

    #: The fields study.json keeps as lists (``coefficients``, ``starts_found``), not as one number each.
    _SERIES: ClassVar[tuple[str, ...]] = ("flexor", "extensor", "start_costs", "start_optima")
    #: The columns of the report's case tables, in order.
    COLUMNS: ClassVar[tuple[str, ...]] = (
        "frequency", "J", "J1", "J2", "tracking_share", "max_u_flexor", "max_u_extensor", "mean_a_flexor",
        "mean_a_extensor", "max_fiber_speed", "rms_error_deg", "amplitude_ratio", "constraint_violation",
        "solve_seconds", "starts", "J_spread")

    @property
    def max_u(self) -> float:
        """Largest excitation of either muscle over the period."""
        return max(self.max_u_flexor, self.max_u_extensor)

    def excitation(self) -> Excitation:
        """The stored optimum (frequency and amplitude set)."""
        return Excitation(self.frequency, np.asarray(self.flexor), np.asarray(self.extensor), self.amplitude)

    def to_json(self) -> dict[str, Any]:
        """The study.json entry."""
        doc: dict[str, Any] = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                               if f.name not in self._SERIES}
        doc["coefficients"] = {"flexor": list(self.flexor), "extensor": list(self.extensor)}
        doc["starts_found"] = [{"J": J, "linear": list(x)}
                               for J, x in zip(self.start_costs, self.start_optima, strict=True)]
        return doc

    @classmethod
    def from_json(cls, doc: Any, where: str) -> CaseRecord:
        """A study.json entry, every field checked (``starts_found`` may be missing: files written before it)."""
        doc = _mapping(doc, where)
        values = _fields_of(cls, doc, where, skip=cls._SERIES)
        coefficients = _mapping(doc.get("coefficients"), f"{where}.coefficients")
        for name in ("flexor", "extensor"):
            c = coefficients.get(name)
            if not isinstance(c, list) or len(c) < 3 or len(c) % 2 == 0:
                raise StudyFileError(f"{where}.coefficients.{name} must be a list of 2K + 1 numbers")
            values[name] = tuple(_number(v, f"{where}.coefficients.{name}") for v in c)
        starts = doc.get("starts_found", [])
        if not isinstance(starts, list):
            raise StudyFileError(f"{where}.starts_found must be a list of {{J, linear}} mappings")
        size = 2 * len(values["flexor"])
        costs, optima = [], []
        for k, start in enumerate(starts):
            at = f"{where}.starts_found[{k}]"
            start = _mapping(start, at)
            linear = start.get("linear")
            if not isinstance(linear, list) or len(linear) != size:
                raise StudyFileError(f"{at}.linear must be a list of {size} numbers (both muscles' linear form)")
            costs.append(_number(start.get("J"), f"{at}.J"))
            optima.append(tuple(_number(v, f"{at}.linear") for v in linear))
        return cls(**values, start_costs=tuple(costs), start_optima=tuple(optima))


@dataclass(frozen=True)
class ResponseSummary:
    """The activation frequency response at one operating point u = c + A sin(2 pi f t)."""

    c: float
    A: float
    frequencies: tuple[float, ...] = field(repr=False)  #: Hz
    gain: tuple[float, ...] = field(repr=False)  #: amp(a) / amp(u)
    phase_deg: tuple[float, ...] = field(repr=False)  #: deg
    bandwidth_3db_hz: float | None  #: Hz, None if the gain never falls to -3 dB
    attenuation_6hz_db: float  #: dB

    def to_json(self) -> dict[str, Any]:
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
                for f in dataclasses.fields(self)}

    @classmethod
    def from_json(cls, doc: Any, where: str) -> ResponseSummary:
        doc = _mapping(doc, where)
        arrays = {}
        for name in ("frequencies", "gain", "phase_deg"):
            values = doc.get(name)
            if not isinstance(values, list):
                raise StudyFileError(f"{where}.{name} must be a list of numbers")
            arrays[name] = tuple(_number(v, f"{where}.{name}") for v in values)
        return cls(c=_number(doc.get("c"), f"{where}.c"), A=_number(doc.get("A"), f"{where}.A"), **arrays,
                   bandwidth_3db_hz=_optional_number(doc.get("bandwidth_3db_hz"), f"{where}.bandwidth_3db_hz"),
                   attenuation_6hz_db=_number(doc.get("attenuation_6hz_db"), f"{where}.attenuation_6hz_db"))


@dataclass(frozen=True)
class CriterionValue:
    """One maximum-tapping-frequency criterion on both sweeps (Hz, None when never met)."""

    definition: str
    value: float | None
    value_small_amplitude: float | None
    at_sweep_end: bool  #: the value is the sweep's last frequency: a lower bound, not a measurement
    at_sweep_end_small_amplitude: bool

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, doc: Any, where: str) -> CriterionValue:
        doc = _mapping(doc, where)
        if not isinstance(doc.get("definition"), str):
            raise StudyFileError(f"{where}.definition must be a string")
        return cls(doc["definition"], _optional_number(doc.get("value"), f"{where}.value"),
                   _optional_number(doc.get("value_small_amplitude"), f"{where}.value_small_amplitude"),
                   bool(doc.get("at_sweep_end")), bool(doc.get("at_sweep_end_small_amplitude")))


@dataclass
class StudyResults:
    """The study.json document: the plan it was run with, each group's cases, and what ``finish`` adds."""

    plan: dict[str, Any]
    cases: dict[str, list[CaseRecord]] = field(default_factory=lambda: {g: [] for g in GROUPS})
    frequency_response: list[ResponseSummary] = field(default_factory=list)
    max_tapping_frequency: dict[str, CriterionValue] = field(default_factory=dict)
    #: The Fourier-against-free comparison (:mod:`finger_tap.optim.parametrization_study`), once run.
    parametrization: ParametrizationResults | None = None
    #: The steady-state part (:mod:`finger_tap.optim.steady_study`), once run.
    steady: SteadyResults | None = None

    def add(self, group: str, record: CaseRecord) -> None:
        """Add a finished case to its group, kept sorted by (frequency, specific tension)."""
        self.cases[group].append(record)
        self.cases[group].sort(key=lambda r: (r.frequency, r.specific_tension))

    def at(self, group: str, frequency: float) -> CaseRecord | None:
        """The group's case at ``frequency`` (the first, for specific tension), if solved."""
        return next((r for r in self.cases[group] if math.isclose(r.frequency, frequency)), None)

    def to_json(self) -> dict[str, Any]:
        doc: dict[str, Any] = {"plan": self.plan}
        doc.update({g: [r.to_json() for r in self.cases[g]] for g in GROUPS})
        if self.frequency_response:
            doc["frequency_response"] = {"operating_points": [p.to_json() for p in self.frequency_response]}
        if self.max_tapping_frequency:
            doc["max_tapping_frequency"] = {k: v.to_json() for k, v in self.max_tapping_frequency.items()}
        if self.parametrization is not None:
            doc["parametrization"] = self.parametrization.to_json()
        if self.steady is not None:
            doc["steady"] = self.steady.to_json()
        return doc

    @classmethod
    def from_json(cls, doc: Any, source: str) -> StudyResults:
        doc = _mapping(doc, source)
        plan = _mapping(doc.get("plan"), f"{source}: 'plan'")
        cases = {}
        for g in GROUPS:
            records = doc.get(g, [])
            if not isinstance(records, list):
                raise StudyFileError(f"{source}: '{g}' must be a list of cases")
            cases[g] = [CaseRecord.from_json(r, f"{source}: {g}[{i}]") for i, r in enumerate(records)]
        response = _mapping(doc.get("frequency_response", {"operating_points": []}), f"{source}: frequency_response")
        points = response.get("operating_points", [])
        if not isinstance(points, list):
            raise StudyFileError(f"{source}: frequency_response.operating_points must be a list")
        criteria = _mapping(doc.get("max_tapping_frequency", {}), f"{source}: max_tapping_frequency")
        from finger_tap.optim.parametrization_records import ParametrizationResults  # it imports this module
        from finger_tap.optim.steady_records import SteadyResults  # so does this one

        parametrization = doc.get("parametrization")
        steady = doc.get("steady")
        return cls(dict(plan), cases,
                   [ResponseSummary.from_json(p, f"{source}: operating_points[{i}]") for i, p in enumerate(points)],
                   {k: CriterionValue.from_json(v, f"{source}: max_tapping_frequency.{k}")
                    for k, v in criteria.items()},
                   None if parametrization is None
                   else ParametrizationResults.from_json(parametrization, f"{source}: parametrization"),
                   None if steady is None else SteadyResults.from_json(steady, f"{source}: steady"))

    @classmethod
    def read(cls, path: Path) -> StudyResults:
        """The study of ``path``, validated."""
        try:
            doc = json.loads(path.read_text())
        except FileNotFoundError:
            raise StudyFileError(f"{path}: no such file") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise StudyFileError(f"{path}: cannot read: {exc}") from None
        except json.JSONDecodeError as exc:
            raise StudyFileError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
        return cls.from_json(doc, str(path))

    def write(self, path: Path) -> None:
        """Write atomically (temporary file, then rename), so an interruption never leaves half a file."""
        write_json(path, self.to_json())


def json_lines(value: Any, depth: int = 0) -> str:
    """JSON text of ``value`` with one record per line: the top-level object's and its objects' entries on their
    own lines, and so the items of every list of objects down to the third level; each of those in one line.

    Everything but the line breaks is json's C encoder (``json.dump`` with ``indent`` runs the pure-Python one:
    the study's 1 MB study.json, written after every record, took 70 ms a write, now 27-42 ms).
    """
    pad, inner = " " * depth, " " * (depth + 1)
    if isinstance(value, Mapping) and value and depth < 2:
        entries = (f"{inner}{json.dumps(str(k))}: {json_lines(v, depth + 1)}" for k, v in value.items())
        return "{\n" + ",\n".join(entries) + f"\n{pad}}}"
    if isinstance(value, list) and value and depth < 3 and all(isinstance(v, Mapping) for v in value):
        return "[\n" + ",\n".join(f"{inner}{json.dumps(v)}" for v in value) + f"\n{pad}]"
    return json.dumps(value)


def write_json(path: Path, document: Mapping[str, Any]) -> None:
    """Write JSON (:func:`json_lines`) atomically: a temporary file beside ``path``, flushed to disk, then renamed
    over it; a write cut short (Ctrl-C, a full disk) leaves ``path`` as it was and removes the temporary file."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        text = json_lines(document) + "\n"
        with open(tmp, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def backup(path: Path) -> Path:
    """Move ``path`` aside to ``<name>.<timestamp>.bak`` (never over an existing file); returns the new path."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    target = path.with_name(f"{path.name}.{stamp}.bak")
    k = 1
    while target.exists():
        target = path.with_name(f"{path.name}.{stamp}-{k}.bak")
        k += 1
    os.replace(path, target)
    return target
