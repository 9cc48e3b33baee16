"""ROS parameters that describe themselves: one descriptor per parameter, from the same table that validates files.

A node is created with ``automatically_declare_parameters_from_overrides`` so every value
given on the command line or in a ``--params-file`` is visible through the public API; each
parameter the node uses is then re-declared with its own :class:`ParameterDescriptor` (type,
description with unit and source, range, read-only). Values are validated by the model's
own tables (:class:`~finger_tap.model.parameter_file.Spec`) before they are declared, so a
node rejects exactly what the CLI rejects, with the same message. What is left over: a key
in a section of the shared file that the node does not use is dropped quietly (every node
reads the one file); an unknown key in a known section is an error; anything else gets a
warning and is ignored.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.node import Node

from finger_tap.model.parameter_file import SECTION_OWNERS, ParameterError, Spec, validated
from finger_tap.model.plant import PLANT_SCHEMA
from finger_tap.optim.task import TASK_SCHEMA

#: Parameters rclpy declares itself.
ROS_OWN = frozenset({"use_sim_time", "start_type_description_service"})
#: Every key of the shared parameter file (each node declares the ones it reads, and checks the others).
SHARED_FILE_KEYS = {**PLANT_SCHEMA, **TASK_SCHEMA}


def spec_descriptor(spec: Spec) -> ParameterDescriptor:
    """The read-only descriptor of a table entry: type, description (with unit and range), range."""
    unit = f" [{spec.unit}]" if spec.unit else ""
    d = ParameterDescriptor(description=f"{spec.description}{unit}", read_only=True,
                            additional_constraints=spec.describe())
    if spec.integer:
        d.type = ParameterType.PARAMETER_INTEGER
        d.integer_range = [IntegerRange(from_value=math.ceil(spec.low + (1 if spec.low_open else 0)),
                                        to_value=int(spec.high), step=1)]
    else:
        d.type = ParameterType.PARAMETER_DOUBLE
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                     to_value=min(float(spec.high), sys.float_info.max), step=0.0)]
    return d


class NodeParameters:
    """Declares a node's parameters with descriptors and accounts for every override it was given."""

    def __init__(self, node: Node):
        self.node = node
        self.source = f"node '{node.get_name()}'"
        self._given = set(node.list_parameters([], 0).names) - ROS_OWN  #: auto-declared from the overrides
        self._used: set[str] = set()

    def _take(self, name: str) -> Any:
        """The override given for ``name`` (None if none), undeclared so it can be declared with a descriptor."""
        self._used.add(name)
        if name not in self._given:
            return None
        value = self.node.get_parameter(name).value
        self.node.undeclare_parameter(name)
        return value

    def table(self, schema: Mapping[str, Spec]) -> dict[str, float | int]:
        """Declare every entry of a model table (read-only) and return the validated values."""
        given = {name: value for name in schema if (value := self._take(name)) is not None}
        values = validated(given, schema, self.source)
        for name, value in values.items():
            self.node.declare_parameter(name, value, spec_descriptor(schema[name]))
        return values

    def declare(self, name: str, default: Any, description: str, *, read_only: bool = True,
                unit: str = "", low: float | None = None, high: float | None = None) -> Any:
        """Declare one node parameter and return its value; a number outside [low, high] is an error.

        A settable double (``read_only=False``) also accepts an int (``ros2 param set ... 5``).
        """
        value = self._take(name)
        value = default if value is None else value
        if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if type(value) is not type(default):
            raise ParameterError(f"{self.source}: '{name}' must be a {type(default).__name__}, "
                                 f"got {type(value).__name__} {value!r}")
        if isinstance(value, (int, float)) and not isinstance(value, bool) and (low is not None or high is not None):
            lo, hi = -math.inf if low is None else low, math.inf if high is None else high
            if not (math.isfinite(value) and lo <= value <= hi):
                raise ParameterError(f"{self.source}: '{name}' must be a finite number in [{lo:g}, {hi:g}] "
                                     f"{unit}".rstrip() + f", got {value!r}")
        d = ParameterDescriptor(description=description + (f" [{unit}]" if unit else ""), read_only=read_only,
                                dynamic_typing=not read_only and isinstance(default, float))
        if isinstance(default, float) and (low is not None or high is not None):
            d.floating_point_range = [FloatingPointRange(
                from_value=-sys.float_info.max if low is None else float(low),
                to_value=sys.float_info.max if high is None else float(high), step=0.0)]
        elif isinstance(default, int) and not isinstance(default, bool) and (low is not None or high is not None):
            d.integer_range = [IntegerRange(from_value=int(low if low is not None else -2**62),
                                            to_value=int(high if high is not None else 2**62), step=1)]
        return self.node.declare_parameter(name, value, d).value

    def leftovers(self) -> list[str]:
        """Drop the overrides no declaration used: keys of the shared file that other nodes read quietly, an
        unknown key in one of its sections is an error; returns the names of the rest (ignored: the node warns)."""
        ignored = []
        for name in sorted(self._given - self._used):
            value = self.node.get_parameter(name).value
            self.node.undeclare_parameter(name)
            if name in SHARED_FILE_KEYS:  # read by another node; still a bad value is an error in every node
                SHARED_FILE_KEYS[name].checked(name, value, self.source)
                continue
            if name.split(".", 1)[0] in SECTION_OWNERS:
                raise ParameterError(f"{self.source}: unknown parameter '{name}' (known: parameters of the "
                                     "sections " + ", ".join(SECTION_OWNERS) + " as in config/finger.yaml)")
            ignored.append(name)
        return ignored
