"""Muscle excitations as Fourier series over the tapping period (MODEL.md section 5).

Paper form, per muscle: ``[A0, A1..AK, B1..BK]`` with
``u(t) = A0/2 + sum_n A_n cos(2 pi n f t + B_n)``.
Linear form: ``[A0, alpha1..alphaK, beta1..betaK]`` with
``u(t) = A0/2 + sum_n alpha_n cos(2 pi n f t) + beta_n sin(2 pi n f t)``,
``alpha_n = A_n cos B_n``, ``beta_n = -A_n sin B_n``: u is linear in these, so the
bound 0 <= u <= 1 becomes linear constraints on a time grid.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numba import njit

from finger_tap.contract import MUSCLES, STATE_NAMES
from finger_tap.errors import InputError
from finger_tap.model.state import STATE_RANGES, STATE_UNITS, State
from finger_tap.model.yaml_file import finite_number, is_number, read_yaml

#: Samples per period used to check 0 <= u <= 1 "anywhere on the period".
CHECK_SAMPLES = 4096
#: Slack allowed on the bound check: optimizers meet constraints to about this; the
#: dynamics clamps u to [a_min, 1] anyway, so such excursions change nothing.
BOUND_TOLERANCE = 1e-5


class CoefficientError(InputError):
    """A coefficient file or set is invalid; the message names the field."""


def paper_to_linear(paper: np.ndarray) -> np.ndarray:
    """Paper form ``[A0, A_1..A_K, B_1..B_K]`` to linear form ``[A0, alpha, beta]`` (last axis)."""
    paper = np.asarray(paper, dtype=float)
    k = (paper.shape[-1] - 1) // 2
    amp, phase = paper[..., 1 : k + 1], paper[..., k + 1 :]
    return np.concatenate([paper[..., :1], amp * np.cos(phase), -amp * np.sin(phase)], axis=-1)


def linear_to_paper(linear: np.ndarray) -> np.ndarray:
    """Linear form to paper form with A_n >= 0 and B_n in (-pi, pi] (last axis)."""
    linear = np.asarray(linear, dtype=float)
    k = (linear.shape[-1] - 1) // 2
    alpha, beta = linear[..., 1 : k + 1], linear[..., k + 1 :]
    return np.concatenate([linear[..., :1], np.hypot(alpha, beta), np.arctan2(-beta, alpha)], axis=-1)


def fourier_basis(frequency: float, t: np.ndarray, order: int) -> np.ndarray:
    """Design matrix of the linear form: columns ``[1/2, cos(n w t)..., sin(n w t)...]``, w = 2 pi f."""
    return _basis(float(frequency), np.ascontiguousarray(np.asarray(t, dtype=float).ravel()), int(order))


@njit(cache=True, error_model="numpy")
def _basis(frequency, t, order):
    # Angle addition from cos(w t), sin(w t): two trigonometric calls per sample.
    out = np.empty((t.size, 2 * order + 1))
    w = 2.0 * math.pi * frequency
    for i in range(t.size):
        c1 = math.cos(w * t[i])
        s1 = math.sin(w * t[i])
        c, s = c1, s1
        out[i, 0] = 0.5
        for n in range(order):
            out[i, 1 + n] = c
            out[i, 1 + order + n] = s
            c, s = c * c1 - s * s1, s * c1 + c * s1
    return out


@dataclass(frozen=True, eq=False)
class Excitation:
    """Fourier excitations of both muscles at one tapping frequency (paper form)."""

    frequency: float  #: Hz, the series' fundamental (the tapping frequency)
    flexor: np.ndarray = field(repr=False)  #: paper-form coefficients, 2K + 1
    extensor: np.ndarray = field(repr=False)  #: paper-form coefficients, 2K + 1
    amplitude: float | None = None  #: rad, tracking amplitude the set was made for, if known

    @property
    def order(self) -> int:
        """Fourier order K."""
        return (len(self.flexor) - 1) // 2

    @property
    def linear(self) -> np.ndarray:
        """(2, 2K + 1) linear-form coefficients, rows flexor, extensor."""
        return paper_to_linear(np.vstack([self.flexor, self.extensor]))

    @classmethod
    def from_linear(cls, frequency: float, linear: np.ndarray, amplitude: float | None = None) -> Excitation:
        """Build from (2, 2K + 1) linear-form coefficients."""
        paper = linear_to_paper(np.asarray(linear, dtype=float).reshape(2, -1))
        return cls(float(frequency), paper[0], paper[1], amplitude)

    def evaluate(self, t: np.ndarray | float) -> np.ndarray:
        """Excitations at times t (s): shape (len(t), 2), columns flexor, extensor."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return fourier_basis(self.frequency, t, self.order) @ self.linear.T

    def bounds(self, samples: int = CHECK_SAMPLES) -> np.ndarray:
        """(2, 2) array of [min, max] of each muscle's u over one period, on ``samples`` points (NaN where the
        period overflows a float's range, as at 5e-324 Hz)."""
        with np.errstate(over="ignore"):
            t = np.arange(samples) / (samples * self.frequency)
        if not np.all(np.isfinite(t)):
            return np.full((2, 2), np.nan)
        u = self.evaluate(t)
        return np.stack([u.min(axis=0), u.max(axis=0)], axis=1)

    def bound_violation(self, samples: int = CHECK_SAMPLES) -> float:
        """Largest excursion of u below 0 or above 1 over the period (0 when feasible)."""
        b = self.bounds(samples)
        return float(max(0.0, -b[:, 0].min(), b[:, 1].max() - 1.0))

    def validated(self, order: int | None = None, source: str = "coefficients") -> Excitation:
        """Self, after checking length, finiteness, frequency and 0 <= u <= 1 over the period."""
        if not (math.isfinite(self.frequency) and 0.0 < self.frequency <= 100.0):
            raise CoefficientError(
                f"{source}: 'frequency' must be a finite number in (0, 100] Hz, got {self.frequency!r}"
            )
        expected = 2 * order + 1 if order is not None else None
        for name in MUSCLES:
            c = getattr(self, name)
            if c.ndim != 1 or c.size < 3 or c.size % 2 == 0 or (expected is not None and c.size != expected):
                want = f"{expected}" if expected is not None else "an odd number (2K + 1, at least 3) of"
                raise CoefficientError(f"{source}: '{name}' must have {want} coefficients, got {c.size}")
            if not np.all(np.isfinite(c)):
                raise CoefficientError(f"{source}: '{name}' coefficients must be finite, got {c.tolist()}")
        if self.flexor.size != self.extensor.size:
            raise CoefficientError(f"{source}: 'flexor' and 'extensor' must have the same number of coefficients")
        b = self.bounds()
        for i, name in enumerate(MUSCLES):
            lo, hi = b[i]
            if not (lo >= -BOUND_TOLERANCE and hi <= 1.0 + BOUND_TOLERANCE):  # NaN (no period to sample) fails
                raise CoefficientError(
                    f"{source}: '{name}' excitation must stay in [0, 1] over the period, "
                    f"ranges over [{lo:.4g}, {hi:.4g}]"
                )
        return self


def excitation_from_mapping(doc: Any, order: int | None = None, source: str = "coefficients") -> Excitation:
    """Validated :class:`Excitation` from a coefficient-file mapping (MODEL.md section 9)."""
    if not isinstance(doc, Mapping):
        raise CoefficientError(f"{source}: expected a mapping with frequency, flexor, extensor")
    allowed = {"frequency", "flexor", "extensor", "amplitude", "metrics", "start"}
    unknown = sorted(set(doc) - allowed)
    if unknown:
        raise CoefficientError(f"{source}: unknown key '{unknown[0]}' (accepted: {', '.join(sorted(allowed))})")
    for key in ("frequency", "flexor", "extensor"):
        if key not in doc:
            raise CoefficientError(f"{source}: missing key '{key}'")
    frequency = finite_number(doc["frequency"], f"{source}: 'frequency'", CoefficientError)
    amplitude = (finite_number(doc["amplitude"], f"{source}: 'amplitude'", CoefficientError)
                 if doc.get("amplitude") is not None else None)
    arrays = {}
    for name in MUSCLES:
        values = doc[name]
        if not isinstance(values, list) or not all(is_number(v) for v in values):
            raise CoefficientError(f"{source}: '{name}' must be a list of numbers, got {values!r}")
        arrays[name] = np.asarray(values, dtype=float)
    start_from_mapping(doc, source)  # a malformed start makes the file invalid for every reader
    return Excitation(frequency, arrays["flexor"], arrays["extensor"], amplitude).validated(order, source)


def start_from_mapping(doc: Mapping[str, Any], source: str = "coefficients") -> State | None:
    """The optional ``start`` of a coefficient file: the state at phase 0 (a periodic optimum's), or None.

    ``start`` maps each of :data:`~finger_tap.contract.STATE_NAMES` to a number in its
    :data:`~finger_tap.model.state.STATE_RANGES` (SI units).
    """
    start = doc.get("start")
    if start is None:
        return None
    if not isinstance(start, Mapping) or set(start) != set(STATE_NAMES):
        got = sorted(start) if isinstance(start, Mapping) else repr(start)
        raise CoefficientError(f"{source}: 'start' must map each of {', '.join(STATE_NAMES)} to a number, got {got}")
    values = []
    for name, (low, high), unit in zip(STATE_NAMES, STATE_RANGES, STATE_UNITS, strict=True):
        value = finite_number(start[name], f"{source}: 'start.{name}'", CoefficientError)
        if not low <= value <= high:
            raise CoefficientError(f"{source}: 'start.{name}' must be in [{low:.4g}, {high:.4g}] {unit}".rstrip()
                                   + f", got {value!r}")
        values.append(value)
    return State(np.array(values))


def load_coefficients(path: str | Path, order: int | None = None) -> Excitation:
    """Read and validate a coefficient YAML file (paper form)."""
    return read_coefficient_file(path, order)[0]


def read_coefficient_file(path: str | Path, order: int | None = None) -> tuple[Excitation, State | None]:
    """The validated set of a coefficient file and its optional start state (:func:`start_from_mapping`)."""
    doc = read_yaml(path, "coefficient file", CoefficientError)
    return excitation_from_mapping(doc, order, str(path)), start_from_mapping(doc, str(path))


def save_coefficients(path: str | Path, excitation: Excitation, metrics: Mapping[str, Any] | None = None,
                      start: State | None = None) -> None:
    """Write a coefficient YAML file (paper form), with optional solve metrics and start state at phase 0."""
    doc: dict[str, Any] = {"frequency": float(excitation.frequency)}
    if excitation.amplitude is not None:
        doc["amplitude"] = float(excitation.amplitude)
    doc["flexor"] = [float(v) for v in excitation.flexor]
    doc["extensor"] = [float(v) for v in excitation.extensor]
    if start is not None:
        doc["start"] = start.as_dict()
    if metrics:
        doc["metrics"] = dict(metrics)
    Path(path).write_text(
        "# finger_tap excitation coefficients, paper form per muscle: [A0, A1..A7, B1..B7]\n"
        "# u(t) = A0/2 + sum_n A_n cos(2 pi n frequency t + B_n)\n"
        + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)
    )
