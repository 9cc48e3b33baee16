"""The parameter space of a population (``config/population.yaml``): what varies, over what range, and why.

Each :class:`Parameter` is one sampled factor: a value in its own unit (N/cm^2, s, or a
scale factor) that multiplies the plant parameters it ``scales`` by ``value / reference``;
at every parameter's reference the plant is the base plant (the paper's subject). The file
is checked as a whole when read, every fault one :class:`SpaceFileError` naming the file
and the key, including ranges whose ends would make a plant the model refuses.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from finger_tap.errors import InputError
from finger_tap.model import Plant
from finger_tap.model.parameter_file import ParameterError, share_directories
from finger_tap.model.plant import PLANT_SCHEMA
from finger_tap.model.yaml_file import read_yaml

#: SALib's names of the distributions a parameter may have, and the extra keys each needs.
DISTRIBUTIONS = {"uniform": ("unif", ()), "logunif": ("logunif", ()), "triang": ("triang", ("peak",)),
                 "truncnorm": ("truncnorm", ("mean", "sd"))}
#: How each muscle's path length at theta = 0 is set for a subject (see the module docstring of the file).
PATHS = ("follows", "fixed")
_PARAMETER_KEYS = {"unit", "range", "distribution", "reference", "scales", "source", "peak", "mean", "sd"}
#: Column names of the subject table that a parameter may not take.
RESERVED = frozenset({"subject", "role", "error", "worker"})


class SpaceFileError(InputError):
    """The parameter space file is unreadable or wrong; the message names the file and the key."""


@dataclass(frozen=True)
class Parameter:
    """One varied property: its range or distribution, the plant parameters it scales, and its source."""

    name: str
    unit: str
    low: float  #: lower bound, in ``unit``
    high: float  #: upper bound, in ``unit``
    distribution: str  #: a key of DISTRIBUTIONS
    reference: float  #: the base plant's value, in ``unit``: the factor applied is value / reference
    scales: tuple[str, ...]  #: dotted plant parameters multiplied by value / reference
    source: str
    shape: tuple[float, ...] = ()  #: (peak,) for triang, (mean, sd) for truncnorm

    def salib_bounds(self) -> list[float]:
        """SALib's ``bounds`` entry: [low, high] plus the distribution's shape numbers."""
        return [self.low, self.high, *self.shape]

    def describe(self) -> dict[str, Any]:
        """The parameter as run.json and the report keep it."""
        return {"name": self.name, "unit": self.unit, "range": [self.low, self.high],
                "distribution": self.distribution, "shape": list(self.shape), "reference": self.reference,
                "scales": list(self.scales), "source": self.source}


@dataclass(frozen=True)
class ParameterSpace:
    """The varied parameters, in file order, and the path-length rule."""

    parameters: tuple[Parameter, ...]
    musculotendon_path: str  #: a value of PATHS
    source: str  #: the file it was read from

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    def reference_values(self) -> dict[str, float]:
        """Every parameter at its reference: the base plant itself (the paper's subject)."""
        return {p.name: p.reference for p in self.parameters}

    def salib_problem(self) -> dict[str, Any]:
        """The SALib problem definition (names, bounds, distributions)."""
        return {"num_vars": len(self.parameters), "names": list(self.names),
                "bounds": [p.salib_bounds() for p in self.parameters],
                "dists": [DISTRIBUTIONS[p.distribution][0] for p in self.parameters]}

    def plant_for(self, base: Plant, values: Mapping[str, float]) -> Plant:
        """The subject's plant: each scaled parameter of ``base`` times value / reference; the path rule applied.

        Raises :class:`~finger_tap.model.ParameterError` when the result is a plant the model refuses.
        """
        flat = base.as_dict()
        # a parameter at its reference changes nothing (so the paper's subject is the base plant bit for bit)
        changed = {key: flat[key] * (values[p.name] / p.reference) for p in self.parameters for key in p.scales
                   if values[p.name] != p.reference}
        if self.musculotendon_path == "follows":
            for muscle in ("flexor", "extensor"):
                fibre, slack = f"{muscle}.optimal_fiber_length", f"{muscle}.tendon_slack_length"
                if fibre in changed or slack in changed:
                    changed[f"{muscle}.musculotendon_length_at_zero"] = (changed.get(fibre, flat[fibre])
                                                                        + changed.get(slack, flat[slack]))
        return base.replace(**changed)

    def describe(self) -> dict[str, Any]:
        """The space as run.json keeps it (a resumed run must have the same)."""
        return {"musculotendon_path": self.musculotendon_path, "parameters": [p.describe() for p in self.parameters]}


def default_space_path() -> Path:
    """The installed ``config/population.yaml`` (the ament share, the prefix, or the source tree)."""
    for root in share_directories():
        if (root / "config" / "population.yaml").is_file():
            return root / "config" / "population.yaml"
    raise SpaceFileError("config/population.yaml not found in the ament index, the prefix or the source tree")


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SpaceFileError(f"{where} must be a finite number, got {value!r}")
    return float(value)


def _parameter(name: str, doc: Any, where: str) -> Parameter:
    if not isinstance(doc, Mapping):
        raise SpaceFileError(f"{where} must be a mapping, got {type(doc).__name__}")
    unknown = sorted(set(doc) - _PARAMETER_KEYS)
    if unknown:
        raise SpaceFileError(f"{where}.{unknown[0]}: unknown key (known: {', '.join(sorted(_PARAMETER_KEYS))})")
    for key in ("range", "scales", "source"):
        if key not in doc:
            raise SpaceFileError(f"{where}: missing '{key}'")
    bounds = doc["range"]
    if not isinstance(bounds, Sequence) or isinstance(bounds, str) or len(bounds) != 2:
        raise SpaceFileError(f"{where}.range must be [low, high], got {bounds!r}")
    low, high = (_number(v, f"{where}.range") for v in bounds)
    if not low < high:
        raise SpaceFileError(f"{where}.range must have low < high, got [{low:g}, {high:g}]")
    distribution = doc.get("distribution", "uniform")
    if distribution not in DISTRIBUTIONS:
        raise SpaceFileError(f"{where}.distribution must be one of {', '.join(DISTRIBUTIONS)}, got {distribution!r}")
    if distribution == "logunif" and low <= 0:
        raise SpaceFileError(f"{where}.range must be positive for a logunif distribution, got [{low:g}, {high:g}]")
    shape = tuple(_number(doc.get(k), f"{where}.{k}") if k in doc else None for k in DISTRIBUTIONS[distribution][1])
    if None in shape:
        missing = DISTRIBUTIONS[distribution][1][shape.index(None)]
        raise SpaceFileError(f"{where}: missing '{missing}' (a {distribution} distribution needs it)")
    if distribution == "triang" and not 0.0 < shape[0] < 1.0:
        raise SpaceFileError(f"{where}.peak must be in (0, 1) (a fraction of the range), got {shape[0]:g}")
    if distribution == "truncnorm" and shape[1] <= 0:
        raise SpaceFileError(f"{where}.sd must be positive, got {shape[1]:g}")
    reference = _number(doc.get("reference", 1.0), f"{where}.reference")
    if reference <= 0:
        raise SpaceFileError(f"{where}.reference must be positive, got {reference:g}")
    scales = doc["scales"]
    if not isinstance(scales, Sequence) or isinstance(scales, str) or not scales:
        raise SpaceFileError(f"{where}.scales must be a non-empty list of plant parameters, got {scales!r}")
    for key in scales:
        if key not in PLANT_SCHEMA or key.endswith("musculotendon_length_at_zero"):
            raise SpaceFileError(f"{where}.scales: {key!r} is not a plant parameter a subject may vary "
                                 "(dotted names of config/finger.yaml; path lengths follow musculotendon_path)")
    source = doc["source"]
    if not isinstance(source, str) or not source.strip():
        raise SpaceFileError(f"{where}.source must say where the range comes from, got {source!r}")
    return Parameter(name, str(doc.get("unit", "")), low, high, distribution, reference, tuple(scales),
                     " ".join(source.split()), shape)


def space_from_mapping(doc: Any, source: str) -> ParameterSpace:
    """A validated :class:`ParameterSpace` from the file's document; ``source`` names it in errors."""
    if not isinstance(doc, Mapping):
        raise SpaceFileError(f"{source}: expected a mapping with 'parameters', got {type(doc).__name__}")
    unknown = sorted(set(doc) - {"parameters", "musculotendon_path"})
    if unknown:
        raise SpaceFileError(f"{source}: {unknown[0]}: unknown key (known: musculotendon_path, parameters)")
    path = doc.get("musculotendon_path", "follows")
    if path not in PATHS:
        raise SpaceFileError(f"{source}: musculotendon_path must be one of {', '.join(PATHS)}, got {path!r}")
    entries = doc.get("parameters")
    if not isinstance(entries, Mapping) or not entries:
        raise SpaceFileError(f"{source}: parameters must be a non-empty mapping of name -> parameter")
    parameters = []
    for name, entry in entries.items():
        where = f"{source}: parameters.{name}"
        if not isinstance(name, str) or not name.isidentifier() or name in RESERVED:
            raise SpaceFileError(f"{where}: a name must be an identifier other than {', '.join(sorted(RESERVED))}")
        parameters.append(_parameter(name, entry, where))
    owners: dict[str, str] = {}
    for p in parameters:
        for key in p.scales:
            if key in owners:
                raise SpaceFileError(f"{source}: parameters.{p.name}.scales: {key} is already scaled by "
                                     f"parameters.{owners[key]} (each plant parameter by one factor)")
            owners[key] = p.name
    return ParameterSpace(tuple(parameters), path, source)


def check_against(space: ParameterSpace, base: Plant) -> None:
    """Each parameter's range ends (the others at reference) and the stiffest corner must give plants the model takes.

    The stiffest corner (every value at the end that speeds the finger's joint mode) is the one the
    plant's joint check is most likely to refuse; an error names the parameter.
    """
    reference = space.reference_values()
    for p in space.parameters:
        for end in (p.low, p.high):
            try:
                space.plant_for(base, {**reference, p.name: end})
            except ParameterError as exc:
                raise SpaceFileError(f"{space.source}: parameters.{p.name}.range: at {end:g} {p.unit} the plant is "
                                     f"refused: {exc}") from None
    stiffening = {"max_isometric_force", "moment_arm"}
    corner = {p.name: (p.high if any(k.split(".")[1] in stiffening for k in p.scales) else p.low)
              for p in space.parameters}
    try:
        space.plant_for(base, corner)
    except ParameterError as exc:
        raise SpaceFileError(f"{space.source}: parameters: the corner {corner} gives a plant the model refuses: "
                             f"{exc}") from None


def load_space(path: str | Path | None, base: Plant) -> ParameterSpace:
    """The validated space of a file (default: the installed config/population.yaml), checked against ``base``."""
    path = Path(path) if path is not None else default_space_path()
    space = space_from_mapping(read_yaml(path, "parameter space file", SpaceFileError), str(path))
    check_against(space, base)
    return space
