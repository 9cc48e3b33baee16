"""The physical plant: the finger, its two musculotendon units, the Thelen constants and the integrator step.

Immutable, and packed once into the flat float array the compiled dynamics reads (as
MuJoCo keeps ``mjModel`` apart from ``mjData``): the state lives in
:mod:`finger_tap.model.state`, the task (what the finger is asked to do) in
:mod:`finger_tap.optim.task`. Read from the ``finger``, ``flexor``, ``extensor``,
``muscle`` and ``simulation`` sections of the shared parameter file
(:mod:`finger_tap.model.parameter_file`); defaults are MODEL.md section 9.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from finger_tap.model import layout
from finger_tap.model.parameter_file import ParameterError, Spec, nested, read_parameter_file, validated

INF = math.inf
PAPER = "Shourijeh et al. 2017, Table 2"
THELEN = "Thelen 2003 as in OpenSim 4.6 Thelen2003Muscle"
OURS = "finger_tap's choice, docs/MODEL.md"


#: Optimal fibre length (paper) and tendon slack length (ours) of both muscles, m; the path at theta = 0 is their
#: sum (the fibre at optimal length and the tendon at slack with no force).
OPTIMAL_FIBER_LENGTH = 0.178
TENDON_SLACK_LENGTH = 0.15
PATH_LENGTH_AT_ZERO = round(OPTIMAL_FIBER_LENGTH + TENDON_SLACK_LENGTH, 12)  #: 0.328, not its float sum


def _muscle_specs(name: str, force: float, pcsa: float) -> dict[str, Spec]:
    return {
        f"{name}.max_isometric_force": Spec(force, 0.0, INF, "N", f"F_max, {pcsa} cm^2 PCSA x 50 N/cm^2 ({PAPER})"),
        f"{name}.optimal_fiber_length": Spec(OPTIMAL_FIBER_LENGTH, 0.0, INF, "m", f"L_opt ({PAPER})"),
        f"{name}.tendon_slack_length": Spec(TENDON_SLACK_LENGTH, 0.0, INF, "m", f"l_s ({OURS})"),
        f"{name}.musculotendon_length_at_zero": Spec(PATH_LENGTH_AT_ZERO, 0.0, INF, "m",
                                                     f"path length at theta = 0, L_opt + l_s ({OURS})"),
        f"{name}.moment_arm": Spec(0.01, 0.0, INF, "m", f"constant moment arm about the MCP joint ({PAPER})"),
    }


#: Dotted name -> accepted values, for every plant parameter.
PLANT_SCHEMA: dict[str, Spec] = {
    "finger.inertia": Spec(5.9e-4, 0.0, INF, "kg m^2", f"composite moment of inertia about the MCP joint ({PAPER})"),
    "finger.mass": Spec(0.065, 0.0, INF, "kg", f"finger mass ({PAPER})", low_open=False),
    "finger.com_distance": Spec(0.044, 0.0, INF, "m", f"MCP joint to centre of mass ({PAPER})", low_open=False),
    "finger.gravity": Spec(9.81, 0.0, INF, "m/s^2", "gravitational acceleration", low_open=False),
    **_muscle_specs("flexor", 310.5, 6.21),
    **_muscle_specs("extensor", 102.5, 2.05),
    "muscle.activation_time_constant": Spec(0.015, 0.0, INF, "s", f"t1, activation ({THELEN})"),
    "muscle.deactivation_time_constant": Spec(0.050, 0.0, INF, "s", f"t2, deactivation ({THELEN})"),
    "muscle.minimum_activation": Spec(0.01, 0.0, 1.0, "", "activation floor a_min (OpenSim)"),
    "muscle.max_contraction_velocity": Spec(10.0, 0.0, INF, "optimal fibre lengths/s", f"v_max ({THELEN})"),
    "muscle.tendon_strain_at_max_force": Spec(0.04, 0.0, 1.0, "", f"eps0, tendon strain at F_max ({THELEN})"),
    "muscle.passive_strain_at_max_force": Spec(0.6, 0.0, INF, "", f"eps0m, passive fibre strain at F_max ({THELEN})"),
    "muscle.active_shape": Spec(0.45, 0.0, INF, "", f"gamma, active force-length width ({THELEN})"),
    "muscle.passive_shape": Spec(5.0, 0.0, INF, "", f"k_pe, passive force-length shape ({THELEN})"),
    "muscle.force_velocity_shape": Spec(0.25, 0.0, INF, "", f"Af, force-velocity curvature ({THELEN})"),
    # above 1 / 0.95 so the force-velocity band edge 0.95 Flen a f_l lies on the lengthening branch
    "muscle.max_lengthening_force": Spec(1.4, 1.0 / 0.95, INF, "", f"Flen, normalized eccentric force ({THELEN})"),
    "simulation.time_step": Spec(5e-4, 0.0, 0.01, "s", f"largest fixed RK4 step ({OURS}, 'Integrator')"),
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
class Simulation:
    """Integrator settings."""

    time_step: float  #: s, largest fixed RK4 step


_SECTIONS = {"finger": Finger, "flexor": Musculotendon, "extensor": Musculotendon, "muscle": MuscleShared,
             "simulation": Simulation}


@dataclass(frozen=True)
class Plant:
    """The finger and its muscles; immutable. Derive variants with :meth:`replace`."""

    finger: Finger
    flexor: Musculotendon
    extensor: Musculotendon
    muscle: MuscleShared
    simulation: Simulation

    def replace(self, **dotted: float) -> Plant:
        """A copy with some dotted keys changed, validated like a file: ``p.replace(**{"finger.mass": 0.05})``."""
        flat = self.as_dict()
        flat.update(dotted)
        return plant_from_dict(flat)

    def as_dict(self) -> dict[str, float]:
        """Flat ``{dotted name: value}`` of every plant parameter."""
        return {
            f"{section.name}.{f.name}": getattr(getattr(self, section.name), f.name)
            for section in dataclasses.fields(self)
            for f in dataclasses.fields(getattr(self, section.name))
        }

    def with_mass_scale(self, scale: float) -> Plant:
        """Finger mass and inertia both multiplied by ``scale`` (the paper's 50 % case)."""
        return self.replace(**{"finger.mass": self.finger.mass * scale,
                               "finger.inertia": self.finger.inertia * scale})

    def with_specific_tension(self, n_per_cm2: float, reference: float = 50.0) -> Plant:
        """Both F_max rescaled from the paper's ``reference`` N/cm^2 to ``n_per_cm2`` (PCSA fixed)."""
        s = n_per_cm2 / reference
        return self.replace(**{"flexor.max_isometric_force": self.flexor.max_isometric_force * s,
                               "extensor.max_isometric_force": self.extensor.max_isometric_force * s})

    @property
    def tendon_toe_strain(self) -> float:
        """eps_toe = 99 eps0 e^3 / (166 e^3 - 67), the toe-to-linear strain (OpenSim)."""
        e3 = math.exp(3.0)
        return 99.0 * self.muscle.tendon_strain_at_max_force * e3 / (166.0 * e3 - 67.0)

    @property
    def tendon_linear_stiffness(self) -> float:
        """k_lin = 0.67 / (eps0 - eps_toe), normalized slope of the linear tendon region."""
        return 0.67 / (self.muscle.tendon_strain_at_max_force - self.tendon_toe_strain)

    @cached_property
    def packed(self) -> np.ndarray:
        """The flat float64 array the compiled dynamics reads (layout in :mod:`finger_tap.model.layout`).

        Packed once per plant and read-only: the compiled kernels share it.
        """
        array = layout.pack(self)
        array.setflags(write=False)
        return array


#: Largest |lambda h| of the finger's joint mode the fixed step may take (RK4 is stable to 2.8 on the imaginary
#: axis; the fibre's mode is substepped at the same limit, see finger_tap.model.dynamics.STABLE_LAMBDA_H).
JOINT_LAMBDA_H = 2.0


def joint_frequency(plant: Plant) -> float:
    """The finger's fastest joint mode, rad/s: sqrt(sum r^2 F_max k_lin / l_s / I), the tendons as springs.

    A stiff tendon (large F_max, short slack length) on a light finger makes the joint a
    fast oscillator; the fixed step must resolve it.
    """
    k = sum(m.moment_arm ** 2 * m.max_isometric_force * plant.tendon_linear_stiffness / m.tendon_slack_length
            for m in (plant.flexor, plant.extensor))
    return math.sqrt(k / plant.finger.inertia)


def _check_joint(plant: Plant, source: str) -> None:
    """The parameters jointly: each path longer than its tendon at theta = 0, and a joint mode the step resolves."""
    for name in ("flexor", "extensor"):
        m: Musculotendon = getattr(plant, name)
        if m.musculotendon_length_at_zero <= m.tendon_slack_length:
            raise ParameterError(
                f"{source}: '{name}.tendon_slack_length' must be shorter than the musculotendon path at theta = 0 "
                f"(< {name}.musculotendon_length_at_zero = {m.musculotendon_length_at_zero:g} m), "
                f"got {m.tendon_slack_length:g} m")
    omega = joint_frequency(plant)
    step = plant.simulation.time_step
    if omega * step > JOINT_LAMBDA_H:
        inertia = plant.finger.inertia * (omega * step / JOINT_LAMBDA_H) ** 2
        raise ParameterError(
            f"{source}: 'finger.inertia' {plant.finger.inertia:g} kg m^2 with these tendons (max_isometric_force, "
            f"tendon_slack_length, moment_arm) makes a joint mode of {omega:.4g} rad/s that "
            f"'simulation.time_step' {step:g} s cannot resolve (needs time_step <= {JOINT_LAMBDA_H / omega:.3g} s, "
            f"or finger.inertia >= {inertia:.3g} kg m^2)")


def plant_from_dict(flat: Mapping[str, Any], source: str = "parameters") -> Plant:
    """Validated :class:`Plant` from ``{dotted name: value}``; missing keys take defaults, ``task.*`` is ignored."""
    values = validated(flat, PLANT_SCHEMA, source)
    plant = Plant(**{name: cls(**nested(values, name)) for name, cls in _SECTIONS.items()})
    _check_joint(plant, source)
    return plant


def load_plant(path: str | Path | None = None, **overrides: float) -> Plant:
    """The plant of a parameter file (default: the installed ``config/finger.yaml``), with dotted overrides."""
    flat = read_parameter_file(path)
    flat.update(overrides)
    return plant_from_dict(flat, str(path) if path is not None else "config/finger.yaml")


def default_plant() -> Plant:
    """The plant with every default of MODEL.md section 9."""
    return plant_from_dict({})
