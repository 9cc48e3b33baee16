"""The shared parameter file: ROS 2 parameter YAML, flattened to dotted names, validated against a table.

The file format is the one ``ros2 run ... --ros-args --params-file`` reads::

    /**:
      ros__parameters:
        finger:
          inertia: 5.9e-4

Nested maps give dotted names (``finger.inertia``). One file holds the plant
(:mod:`finger_tap.model.plant`) and the task (:mod:`finger_tap.optim.task`): each reader
validates its own sections against its own table of :class:`Spec` (the same tables give
every ROS parameter its descriptor), and every key may be omitted (its default is used).
An unknown key, a wrong type, a non-finite or out-of-range value raises
:class:`ParameterError` naming the dotted key and the accepted range.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from finger_tap.errors import InputError
from finger_tap.model.yaml_file import read_yaml

#: Sections of the shared file, in file order, and the layer that reads each.
SECTION_OWNERS = {
    "finger": "finger_tap.model.plant", "flexor": "finger_tap.model.plant", "extensor": "finger_tap.model.plant",
    "muscle": "finger_tap.model.plant", "task": "finger_tap.optim.task", "simulation": "finger_tap.model.plant",
}


class ParameterError(InputError):
    """A parameter file or value is invalid; the message names the dotted key."""


@dataclass(frozen=True)
class Spec:
    """One parameter: its default, accepted values (a number in, or on, [low, high]), unit and meaning."""

    default: float
    low: float
    high: float
    unit: str
    description: str  #: what it is, with its source (paper, Thelen/OpenSim, or ours)
    low_open: bool = True
    integer: bool = False

    def describe(self) -> str:
        """The accepted values in words: ``a finite number in (0, inf] kg``."""
        left = "(" if self.low_open else "["
        kind = "an integer" if self.integer else "a finite number"
        return f"{kind} in {left}{self.low:g}, {self.high:g}] {self.unit}".rstrip()

    def accepts(self, value: float) -> bool:
        """Whether a finite ``value`` lies in the accepted range."""
        above = value > self.low if self.low_open else value >= self.low
        return above and value <= self.high

    def checked(self, key: str, value: Any, source: str) -> float | int:
        """``value`` as a float (or int), or a :class:`ParameterError` naming ``key`` and the range."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"{source}: '{key}' must be {self.describe()}, got {type(value).__name__} {value!r}")
        if not math.isfinite(value) or not self.accepts(value) or (self.integer and float(value) != int(value)):
            raise ParameterError(f"{source}: '{key}' must be {self.describe()}, got {value!r}")
        return int(value) if self.integer else float(value)


def validated(flat: Mapping[str, Any], schema: Mapping[str, Spec], source: str) -> dict[str, float | int]:
    """Every key of ``schema`` with its value from ``flat`` (or its default), checked.

    Keys of ``flat`` in a section of ``schema`` that the schema does not name are errors;
    keys in no known section (:data:`SECTION_OWNERS`) are errors too; keys of the other
    known sections are left to their own readers.
    """
    sections = {key.split(".", 1)[0] for key in schema}
    for key in sorted(flat):
        section = key.split(".", 1)[0]
        if key not in schema and (section in sections or section not in SECTION_OWNERS):
            known = ", ".join(sorted(k for k in schema if k.split(".", 1)[0] == section)) or \
                f"sections {', '.join(SECTION_OWNERS)}"
            raise ParameterError(f"{source}: unknown parameter '{key}' (known: {known})")
    return {key: spec.checked(key, flat.get(key, spec.default), source) for key, spec in schema.items()}


def nested(flat: Mapping[str, float | int], section: str) -> dict[str, float | int]:
    """The entries of one section, keyed by the name after the section: ``{"inertia": 5.9e-4, ...}``."""
    prefix = section + "."
    return {key[len(prefix):]: value for key, value in flat.items() if key.startswith(prefix)}


def default_parameters_path() -> Path:
    """The installed ``config/finger.yaml``.

    Looked up in the ament index (a colcon install), then in ``<prefix>/share/finger_tap``
    (``pip install .``), then in the source tree (``pip install -e .``).
    """
    for root in share_directories():
        if (root / "config" / "finger.yaml").is_file():
            return root / "config" / "finger.yaml"
    raise ParameterError("config/finger.yaml not found in the ament index, the prefix or the source tree")


def share_directories() -> list[Path]:
    """Where the package's installed data may be: the ament share dir, the prefix's, the source tree."""
    candidates = []
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

        try:
            candidates.append(Path(get_package_share_directory("finger_tap")))
        except (PackageNotFoundError, OSError):  # not in the index, or no AMENT_PREFIX_PATH
            pass
    except ImportError:
        pass
    return [*candidates, Path(sys.prefix) / "share" / "finger_tap", Path(__file__).resolve().parents[2]]


def read_parameter_file(path: str | Path | None = None) -> dict[str, Any]:
    """The flattened ``{dotted name: value}`` of a parameter file (default: the installed one), unvalidated."""
    path = Path(path) if path is not None else default_parameters_path()
    return flatten_ros_parameters(read_yaml(path, "parameter file", ParameterError), str(path))


def flatten_ros_parameters(document: Any, source: str = "parameters") -> dict[str, Any]:
    """Flatten a ROS 2 parameter document to ``{dotted name: value}``.

    Accepts ``{node_or_/**: {ros__parameters: {...}}}`` (every node section is merged,
    as a node matching all of them would see) or a bare nested mapping.
    """
    if document is None:
        return {}
    if not isinstance(document, Mapping):
        raise ParameterError(f"{source}: expected a mapping at the top level, got {type(document).__name__}")
    if any(isinstance(v, Mapping) and "ros__parameters" in v for v in document.values()):
        merged: dict[str, Any] = {}
        for node, body in document.items():
            if not (isinstance(body, Mapping) and "ros__parameters" in body):
                raise ParameterError(f"{source}: node section '{node}' has no ros__parameters")
            merged.update(_flatten(body["ros__parameters"] or {}, ""))
        return merged
    return _flatten(document, "")


def _flatten(tree: Mapping, prefix: str) -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(_flatten(value, name + "."))
        else:
            flat[name] = value
    return flat
