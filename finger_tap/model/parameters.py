"""Model parameters: typed, immutable, loaded from ROS 2 parameter YAML and validated.

The file format is the one ``ros2 run ... --ros-args --params-file`` reads::

    /**:
      ros__parameters:
        finger:
          inertia: 5.9e-4

Nested maps give dotted names (``finger.inertia``). Every key may be omitted (the
defaults below are MODEL.md section 9); an unknown key, a wrong type, a non-finite
or out-of-range value raises :class:`ParameterError` naming the dotted key and the
accepted range.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from finger_tap.errors import InputError


class ParameterError(InputError):
    """A parameter file or value is invalid; the message names the dotted key."""


@dataclass(frozen=True)
class Spec:
    """Accepted values of one parameter: a number in (or on) [low, high]."""

    default: float
    low: float
    high: float
    unit: str
    low_open: bool = True
    integer: bool = False

    def describe(self) -> str:
        left = "(" if self.low_open else "["
        kind = "an integer" if self.integer else "a finite number"
        return f"{kind} in {left}{self.low:g}, {self.high:g}] {self.unit}".rstrip()

    def accepts(self, value: float) -> bool:
        above = value > self.low if self.low_open else value >= self.low
        return above and value <= self.high


INF = math.inf

# Dotted name -> accepted values. Defaults are MODEL.md section 9.
SCHEMA: dict[str, Spec] = {
    "finger.inertia": Spec(5.9e-4, 0.0, INF, "kg m^2"),
    "finger.mass": Spec(0.065, 0.0, INF, "kg", low_open=False),
    "finger.com_distance": Spec(0.044, 0.0, INF, "m", low_open=False),
    "finger.gravity": Spec(9.81, 0.0, INF, "m/s^2", low_open=False),
    **{
        f"{m}.{k}": spec
        for m, force in (("flexor", 310.5), ("extensor", 102.5))
        for k, spec in (
            ("max_isometric_force", Spec(force, 0.0, INF, "N")),
            ("optimal_fiber_length", Spec(0.178, 0.0, INF, "m")),
            ("tendon_slack_length", Spec(0.15, 0.0, INF, "m")),
            ("musculotendon_length_at_zero", Spec(0.328, 0.0, INF, "m")),
            ("moment_arm", Spec(0.01, 0.0, INF, "m")),
        )
    },
    "muscle.activation_time_constant": Spec(0.015, 0.0, INF, "s"),
    "muscle.deactivation_time_constant": Spec(0.050, 0.0, INF, "s"),
    "muscle.minimum_activation": Spec(0.01, 0.0, 1.0, "", low_open=True),
    "muscle.max_contraction_velocity": Spec(10.0, 0.0, INF, "optimal fibre lengths/s"),
    "muscle.tendon_strain_at_max_force": Spec(0.04, 0.0, 1.0, ""),
    "muscle.passive_strain_at_max_force": Spec(0.6, 0.0, INF, ""),
    "muscle.active_shape": Spec(0.45, 0.0, INF, ""),
    "muscle.passive_shape": Spec(5.0, 0.0, INF, ""),
    "muscle.force_velocity_shape": Spec(0.25, 0.0, INF, ""),
    # above 1 / 0.95 so the force-velocity band edge 0.95 Flen a f_l lies on the lengthening branch
    "muscle.max_lengthening_force": Spec(1.4, 1.0 / 0.95, INF, ""),
    "task.frequency": Spec(2.0, 0.0, 100.0, "Hz"),
    "task.amplitude": Spec(0.31, 0.0, math.pi / 2, "rad"),
    "task.cycles": Spec(3, 1, 1000, "", low_open=False, integer=True),
    "task.effort_weight": Spec(0.1, 0.0, 1.0, "", low_open=False),
    "task.fourier_order": Spec(7, 1, 50, "", low_open=False, integer=True),
    "simulation.time_step": Spec(5e-4, 0.0, 0.01, "s"),
}


@dataclass(frozen=True)
class Finger:
    """Rigid finger about the MCP joint."""

    inertia: float  #: kg m^2
    mass: float  #: kg
    com_distance: float  #: m
    gravity: float  #: m/s^2


@dataclass(frozen=True)
class Musculotendon:
    """One muscle's own parameters (zero pennation, constant moment arm)."""

    max_isometric_force: float  #: N
    optimal_fiber_length: float  #: m
    tendon_slack_length: float  #: m
    musculotendon_length_at_zero: float  #: m, path length at theta = 0
    moment_arm: float  #: m


@dataclass(frozen=True)
class MuscleShared:
    """Thelen 2003 constants shared by both muscles."""

    activation_time_constant: float  #: s
    deactivation_time_constant: float  #: s
    minimum_activation: float  #: dimensionless
    max_contraction_velocity: float  #: optimal fibre lengths per second
    tendon_strain_at_max_force: float  #: eps0
    passive_strain_at_max_force: float  #: eps0m
    active_shape: float  #: gamma
    passive_shape: float  #: k_pe
    force_velocity_shape: float  #: Af
    max_lengthening_force: float  #: Flen


@dataclass(frozen=True)
class Task:
    """The tracking task theta_d = amplitude sin(2 pi frequency t) and its cost."""

    frequency: float  #: Hz
    amplitude: float  #: rad
    cycles: int
    effort_weight: float  #: mu
    fourier_order: int

    @property
    def duration(self) -> float:
        """Simulated time N tau_d, s."""
        return self.cycles / self.frequency

    @property
    def n_coefficients(self) -> int:
        """Fourier coefficients per muscle, 2 * order + 1."""
        return 2 * self.fourier_order + 1


@dataclass(frozen=True)
class Simulation:
    """Integrator settings."""

    time_step: float  #: s, largest fixed RK4 step


@dataclass(frozen=True)
class Parameters:
    """Everything the model needs; immutable. Derive variants with :meth:`replace`."""

    finger: Finger
    flexor: Musculotendon
    extensor: Musculotendon
    muscle: MuscleShared
    task: Task
    simulation: Simulation

    def replace(self, **dotted: float) -> Parameters:
        """A copy with some dotted keys changed, validated like a file: ``p.replace(**{"task.frequency": 6.0})``."""
        flat = self.as_dict()
        flat.update(dotted)
        return from_dict(flat)

    def as_dict(self) -> dict[str, float]:
        """Flat ``{dotted name: value}`` of every parameter."""
        return {
            f"{section.name}.{f.name}": getattr(getattr(self, section.name), f.name)
            for section in dataclasses.fields(self)
            for f in dataclasses.fields(getattr(self, section.name))
        }

    def with_mass_scale(self, scale: float) -> Parameters:
        """Finger mass and inertia both multiplied by ``scale`` (the paper's 50 % case)."""
        return self.replace(**{
            "finger.mass": self.finger.mass * scale,
            "finger.inertia": self.finger.inertia * scale,
        })

    def with_specific_tension(self, n_per_cm2: float, reference: float = 50.0) -> Parameters:
        """Both F_max rescaled from the paper's 50 N/cm^2 to ``n_per_cm2`` (PCSA fixed)."""
        s = n_per_cm2 / reference
        return self.replace(**{
            "flexor.max_isometric_force": self.flexor.max_isometric_force * s,
            "extensor.max_isometric_force": self.extensor.max_isometric_force * s,
        })

    @property
    def tendon_toe_strain(self) -> float:
        """eps_toe = 99 eps0 e^3 / (166 e^3 - 67), the toe-to-linear strain (OpenSim)."""
        e3 = math.exp(3.0)
        return 99.0 * self.muscle.tendon_strain_at_max_force * e3 / (166.0 * e3 - 67.0)

    @property
    def tendon_linear_stiffness(self) -> float:
        """k_lin = 0.67 / (eps0 - eps_toe), normalized slope of the linear tendon region."""
        return 0.67 / (self.muscle.tendon_strain_at_max_force - self.tendon_toe_strain)

    def packed(self) -> np.ndarray:
        """The flat float64 array the compiled dynamics reads (layout in :mod:`finger_tap.model.layout`)."""
        from finger_tap.model import layout

        return layout.pack(self)


_SECTIONS = {
    "finger": Finger,
    "flexor": Musculotendon,
    "extensor": Musculotendon,
    "muscle": MuscleShared,
    "task": Task,
    "simulation": Simulation,
}


def default_parameters_path() -> Path:
    """The installed ``config/finger.yaml``.

    Looked up in the ament index (a colcon install), then in ``<prefix>/share/finger_tap``
    (``pip install .``), then in the source tree (``pip install -e .``).
    """
    candidates = []
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

        try:
            candidates.append(Path(get_package_share_directory("finger_tap")))
        except (PackageNotFoundError, OSError):  # not in the index, or no AMENT_PREFIX_PATH
            pass
    except ImportError:
        pass
    candidates += [Path(sys.prefix) / "share" / "finger_tap", Path(__file__).resolve().parents[2]]
    for root in candidates:
        if (root / "config" / "finger.yaml").is_file():
            return root / "config" / "finger.yaml"
    raise ParameterError("config/finger.yaml not found in the ament index, the prefix or the source tree")


def defaults() -> Parameters:
    """Parameters with every default of MODEL.md section 9."""
    return from_dict({})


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
            merged.update(_flatten(body["ros__parameters"] or {}, "", source))
        return merged
    return _flatten(document, "", source)


def _flatten(tree: Mapping, prefix: str, source: str) -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(_flatten(value, name + ".", source))
        else:
            flat[name] = value
    return flat


def load_parameters(path: str | Path | None = None, **overrides: float) -> Parameters:
    """Load and validate a parameter file (default: the installed ``config/finger.yaml``).

    ``overrides`` are dotted keys given as keyword arguments via ``**{"task.frequency": 6.0}``.
    """
    path = Path(path) if path is not None else default_parameters_path()
    if not path.is_file():
        raise ParameterError(f"parameter file not found: {path}")
    try:
        document = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ParameterError(f"{path}: malformed YAML: {str(exc).splitlines()[0]}") from None
    flat = flatten_ros_parameters(document, str(path))
    flat.update(overrides)
    return from_dict(flat, source=str(path))


def from_dict(flat: Mapping[str, Any], source: str = "parameters") -> Parameters:
    """Build validated :class:`Parameters` from ``{dotted name: value}``; missing keys take defaults."""
    unknown = sorted(set(flat) - set(SCHEMA))
    if unknown:
        raise ParameterError(
            f"{source}: unknown parameter '{unknown[0]}' (known: {', '.join(sorted(SCHEMA))})"
        )
    values = {key: _checked(key, flat.get(key, spec.default), spec, source) for key, spec in SCHEMA.items()}
    sections = {
        name: cls(**{k.split(".", 1)[1]: v for k, v in values.items() if k.split(".", 1)[0] == name})
        for name, cls in _SECTIONS.items()
    }
    params = Parameters(**sections)
    _check_geometry(params, source)
    return params


def _checked(key: str, value: Any, spec: Spec, source: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(
            f"{source}: '{key}' must be {spec.describe()}, got {type(value).__name__} {value!r}"
        )
    if spec.integer and float(value) != int(value):
        raise ParameterError(f"{source}: '{key}' must be {spec.describe()}, got {value!r}")
    if not math.isfinite(value) or not spec.accepts(value):
        raise ParameterError(f"{source}: '{key}' must be {spec.describe()}, got {value!r}")
    return int(value) if spec.integer else float(value)


def _check_geometry(p: Parameters, source: str) -> None:
    """Each musculotendon path must be longer than its tendon at rest, over the task's range."""
    for name in ("flexor", "extensor"):
        m: Musculotendon = getattr(p, name)
        shortest = m.musculotendon_length_at_zero - m.moment_arm * p.task.amplitude
        if shortest <= m.tendon_slack_length:
            raise ParameterError(
                f"{source}: '{name}.tendon_slack_length' must be shorter than the musculotendon path "
                f"over the task (< {shortest:g} m = {name}.musculotendon_length_at_zero - "
                f"{name}.moment_arm * task.amplitude), got {m.tendon_slack_length:g} m"
            )
