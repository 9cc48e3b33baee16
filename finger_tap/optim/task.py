"""The tapping task: track theta_d = A sin(2 pi f t) over N cycles at the cost J = mu J1 + (1 - mu) J2.

The one home of the task's formulas (MODEL.md section 6): the desired motion
(:meth:`Task.desired_angle`, :meth:`Task.desired_velocity`), the start on it
(:meth:`Task.start_state`: theta_d(0), theta_d'(0), a = u(0), fibres static), the cost
(:meth:`Task.cost`) and its parts J1 (effort, mean of a_f^2 + a_e^2) and J2 (tracking,
mean of ((theta - theta_d) / A)^2), computed by the model's integrator against
:meth:`Task.reference`. Read from the ``task`` section of the shared parameter file.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from finger_tap.model import Excitation, Plant, Reference, State, Trajectory, simulate, static_start
from finger_tap.model.parameter_file import ParameterError, Spec, nested, read_parameter_file, validated

PAPER = "Shourijeh et al. 2017"

#: Dotted name -> accepted values, for every task parameter.
TASK_SCHEMA: dict[str, Spec] = {
    "task.frequency": Spec(2.0, 0.0, 100.0, "Hz", "tapping frequency f_d of theta_d = A sin(2 pi f_d t)"),
    "task.amplitude": Spec(0.31, 0.0, math.pi / 2, "rad", f"A, amplitude of theta_d (about 18 deg, {PAPER})"),
    "task.cycles": Spec(3, 1, 1000, "", f"N, simulated cycles of the cost ({PAPER})", low_open=False, integer=True),
    "task.effort_weight": Spec(0.1, 0.0, 1.0, "", f"mu in J = mu J1 + (1 - mu) J2 ({PAPER})", low_open=False),
    "task.fourier_order": Spec(7, 1, 50, "", f"order K of the excitation Fourier series ({PAPER})", low_open=False,
                               integer=True),
}


@dataclass(frozen=True)
class Task:
    """The tracking task theta_d = amplitude sin(2 pi frequency t) and its cost; immutable."""

    frequency: float  #: Hz
    amplitude: float  #: rad
    cycles: int
    effort_weight: float  #: mu
    fourier_order: int

    @property
    def period(self) -> float:
        """tau_d = 1 / f_d, s."""
        return 1.0 / self.frequency

    @property
    def duration(self) -> float:
        """Simulated time N tau_d, s."""
        return self.cycles / self.frequency

    @property
    def n_coefficients(self) -> int:
        """Fourier coefficients per muscle, 2 K + 1."""
        return 2 * self.fourier_order + 1

    def replace(self, **fields: float) -> Task:
        """A copy with some fields changed, validated like a file: ``task.replace(frequency=6.0)``."""
        flat = {f"task.{k}": v for k, v in dataclasses.asdict(self).items()}
        unknown = sorted(set(fields) - {f.name for f in dataclasses.fields(self)})
        if unknown:
            raise ParameterError(f"unknown task field '{unknown[0]}'")
        flat.update({f"task.{k}": v for k, v in fields.items()})
        return task_from_dict(flat)

    def matching(self, excitation: Excitation) -> Task:
        """This task at the excitation's frequency (and amplitude, when the set names one)."""
        changes: dict[str, float] = {"frequency": excitation.frequency}
        if excitation.amplitude is not None:
            changes["amplitude"] = excitation.amplitude
        return self.replace(**changes)

    def desired_angle(self, t: np.ndarray | float) -> np.ndarray:
        """theta_d(t) = A sin(2 pi f t), rad, at times t (s) from phase 0."""
        return self.amplitude * np.sin(2.0 * math.pi * self.frequency * np.asarray(t, dtype=float))

    def desired_velocity(self, t: np.ndarray | float) -> np.ndarray:
        """theta_d'(t) = 2 pi f A cos(2 pi f t), rad/s."""
        w = 2.0 * math.pi * self.frequency
        return self.amplitude * w * np.cos(w * np.asarray(t, dtype=float))

    def reference(self) -> Reference:
        """theta_d with the amplitude as the error scale: what J2 is measured against."""
        return Reference(self.desired_angle, self.amplitude)

    def cost(self, effort: float | np.ndarray, tracking: float | np.ndarray) -> float | np.ndarray:
        """J = mu J1 + (1 - mu) J2."""
        return self.effort_weight * effort + (1.0 - self.effort_weight) * tracking

    def start_state(self, plant: Plant, excitation: Excitation) -> State:
        """MODEL.md section 6 start: theta_d(0), theta_d'(0), a = u(0), fibres in static equilibrium."""
        return static_start(plant, float(self.desired_angle(0.0)), float(self.desired_velocity(0.0)),
                            excitation.evaluate(0.0)[0])

    def simulate(self, plant: Plant, excitation: Excitation, start: State | None = None, t_end: float | None = None,
                 dt_out: float | None = None) -> Trajectory:
        """The run of ``excitation`` scored on this task: from :meth:`start_state` (unless ``start``), for
        :attr:`duration` (unless ``t_end``, s); J1 and J2 in the trajectory, J = :meth:`cost` of them."""
        start = self.start_state(plant, excitation) if start is None else start
        return simulate(plant, excitation, start, self.duration if t_end is None else t_end, dt_out,
                        self.reference())


def check_reachable(plant: Plant, task: Task, source: str = "parameters") -> None:
    """Each muscle's path must stay longer than its tendon at rest over the task's range theta in [-A, A]."""
    for name in ("flexor", "extensor"):
        m = getattr(plant, name)
        shortest = m.musculotendon_length_at_zero - m.moment_arm * task.amplitude
        if shortest <= m.tendon_slack_length:
            raise ParameterError(
                f"{source}: '{name}.tendon_slack_length' must be shorter than the musculotendon path over the task "
                f"(< {shortest:g} m = {name}.musculotendon_length_at_zero - {name}.moment_arm * task.amplitude), "
                f"got {m.tendon_slack_length:g} m")


def task_from_dict(flat: Mapping[str, Any], source: str = "parameters") -> Task:
    """Validated :class:`Task` from ``{dotted name: value}``; missing keys take defaults, plant keys are ignored."""
    return Task(**nested(validated(flat, TASK_SCHEMA, source), "task"))


def load_task(path: str | Path | None = None, **overrides: float) -> Task:
    """The task of a parameter file (default: the installed ``config/finger.yaml``), with dotted overrides."""
    flat = read_parameter_file(path)
    flat.update(overrides)
    return task_from_dict(flat, str(path) if path is not None else "config/finger.yaml")


def default_task() -> Task:
    """The task with every default of MODEL.md section 9 (2 Hz, 0.31 rad, 3 cycles, mu = 0.1, order 7)."""
    return task_from_dict({})
