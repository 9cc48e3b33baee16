"""Excitations given as a table of samples (free-control optima), and their YAML table file.

A table holds times t_j (s, strictly increasing from 0) and both muscles' excitations
u_j, interpolated piecewise: ``linear`` between consecutive rows, or ``quadratic``
through each consecutive triple of rows (0, 1, 2), (2, 3, 4), ... (the Hermite-Simpson
control: node, midpoint, node). Interpolated values are clipped to [0, 1]. A
``periodic`` table spans exactly one period 1 / frequency and repeats.

File (YAML; ``finger-tap optimize --free`` writes it, ``finger-tap simulate`` reads it)::

    frequency: 6.0            # Hz, the task the excitation was made for
    amplitude: 0.31           # rad (optional)
    periodic: false           # true: one period, repeated
    interpolation: quadratic  # or linear
    columns: [t, u_flexor, u_extensor]
    table:                    # one row per sample: s, -, -
    - [0.0, 0.01, 0.3]
    - ...
    metrics: {...}            # optional: how the table was made (see docs/OPTIMIZATION.md)

An invalid file raises :class:`TableError` naming the field.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from finger_tap.errors import InputError
from finger_tap.model.excitation import CoefficientError, Excitation, excitation_from_mapping, start_from_mapping
from finger_tap.model.state import State
from finger_tap.model.yaml_file import finite_number, is_number, read_yaml

COLUMNS = ("t", "u_flexor", "u_extensor")
INTERPOLATIONS = ("linear", "quadratic")
#: Slack on 0 <= u <= 1 in a file (IPOPT meets bounds to about 1e-8; u is clipped on evaluation).
BOUND_TOLERANCE = 1e-6
#: Relative slack on time comparisons (a periodic table's last row, evaluation at the table's end).
TIME_TOLERANCE = 1e-9


class TableError(InputError):
    """An excitation table or table file is invalid; the message names the field."""


@dataclass(frozen=True, eq=False)
class TableExcitation:
    """Both muscles' excitations as samples (t_j, u_j) interpolated piecewise; ``evaluate`` as :class:`Excitation`."""

    frequency: float  #: Hz, the tapping frequency of the task
    t: np.ndarray = field(repr=False)  #: s, (n,), strictly increasing from 0
    u: np.ndarray = field(repr=False)  #: (n, 2), columns flexor, extensor
    amplitude: float | None = None  #: rad, the task's amplitude, if known
    interpolation: str = "quadratic"  #: "linear" or "quadratic" (triples of rows)
    periodic: bool = False  #: the table spans one period 1 / frequency and repeats

    @property
    def span(self) -> float:
        """Last time of the table, s (for a periodic table, the period)."""
        return float(self.t[-1])

    def evaluate(self, t: np.ndarray | float) -> np.ndarray:
        """Excitations at times t (s), shape (len(t), 2), clipped to [0, 1].

        Raises ValueError for a time outside [0, span] of a table that is not periodic.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        span = self.span
        if self.periodic:
            t = np.mod(t, span)
        elif t.size and (t.min() < -TIME_TOLERANCE * span or t.max() > span * (1.0 + TIME_TOLERANCE)):
            raise ValueError(f"times outside the table's [0, {span:g}] s")
        if self.interpolation == "linear":
            u = np.column_stack([np.interp(t, self.t, self.u[:, m]) for m in range(2)])
        else:
            u = self._quadratic(t)
        return np.clip(u, 0.0, 1.0)

    def _quadratic(self, t: np.ndarray) -> np.ndarray:
        """Lagrange quadratic through rows (2k, 2k + 1, 2k + 2) on [t_2k, t_2k+2]."""
        nodes = self.t[::2]
        k = np.clip(np.searchsorted(nodes, t, side="right") - 1, 0, nodes.size - 2)
        t0, t1, t2 = self.t[2 * k], self.t[2 * k + 1], self.t[2 * k + 2]
        l0 = (t - t1) * (t - t2) / ((t0 - t1) * (t0 - t2))
        l1 = (t - t0) * (t - t2) / ((t1 - t0) * (t1 - t2))
        l2 = (t - t0) * (t - t1) / ((t2 - t0) * (t2 - t1))
        return l0[:, None] * self.u[2 * k] + l1[:, None] * self.u[2 * k + 1] + l2[:, None] * self.u[2 * k + 2]

    def validated(self, source: str = "table") -> TableExcitation:
        """Self, after checking frequency, amplitude, interpolation, times and 0 <= u <= 1."""
        if not (math.isfinite(self.frequency) and 0.0 < self.frequency <= 100.0):
            raise TableError(f"{source}: 'frequency' must be a finite number in (0, 100] Hz, got {self.frequency!r}")
        if self.amplitude is not None and not (math.isfinite(self.amplitude) and 0.0 < self.amplitude <= math.pi / 2):
            raise TableError(f"{source}: 'amplitude' must be a finite number in (0, pi/2] rad, got {self.amplitude!r}")
        if self.interpolation not in INTERPOLATIONS:
            raise TableError(f"{source}: 'interpolation' must be one of {', '.join(INTERPOLATIONS)}, "
                             f"got {self.interpolation!r}")
        n = self.t.size
        if self.interpolation == "quadratic" and (n < 3 or n % 2 == 0):
            raise TableError(f"{source}: 'table' must have an odd number (at least 3) of rows for quadratic "
                             f"interpolation, got {n}")
        if n < 2:
            raise TableError(f"{source}: 'table' must have at least 2 rows, got {n}")
        if not (np.all(np.isfinite(self.t)) and np.all(np.isfinite(self.u))):
            raise TableError(f"{source}: 'table' entries must be finite numbers")
        if self.t[0] != 0.0 or np.any(np.diff(self.t) <= 0.0):
            raise TableError(f"{source}: 'table' times (column t) must start at 0 and strictly increase")
        lo, hi = float(self.u.min()), float(self.u.max())
        if lo < -BOUND_TOLERANCE or hi > 1.0 + BOUND_TOLERANCE:
            raise TableError(f"{source}: 'table' excitations must lie in [0, 1], range over [{lo:.4g}, {hi:.4g}]")
        if self.periodic and abs(self.span * self.frequency - 1.0) > TIME_TOLERANCE:
            raise TableError(f"{source}: 'table' of a periodic excitation must end at one period "
                             f"1/frequency = {1.0 / self.frequency:g} s, ends at {self.span:g} s")
        return self


def is_table_document(doc: Any) -> bool:
    """Whether a parsed YAML document is a table file (it has a ``table`` key) rather than a coefficient file."""
    return isinstance(doc, Mapping) and "table" in doc


def table_from_mapping(doc: Any, source: str = "table") -> TableExcitation:
    """Validated :class:`TableExcitation` from a parsed table file."""
    if not isinstance(doc, Mapping):
        raise TableError(f"{source}: expected a mapping with frequency, columns, table")
    allowed = {"frequency", "amplitude", "periodic", "interpolation", "columns", "table", "metrics"}
    unknown = sorted(set(doc) - allowed)
    if unknown:
        raise TableError(f"{source}: unknown key '{unknown[0]}' (accepted: {', '.join(sorted(allowed))})")
    for key in ("frequency", "columns", "table"):
        if key not in doc:
            raise TableError(f"{source}: missing key '{key}'")
    if doc["columns"] != list(COLUMNS):
        raise TableError(f"{source}: 'columns' must be {list(COLUMNS)}, got {doc['columns']!r}")
    rows = doc["table"]
    if not (isinstance(rows, list) and all(
            isinstance(row, list) and len(row) == 3 and all(is_number(v) for v in row) for row in rows)):
        raise TableError(f"{source}: 'table' must be a list of rows [t, u_flexor, u_extensor] of numbers")
    periodic = doc.get("periodic", False)
    if not isinstance(periodic, bool):
        raise TableError(f"{source}: 'periodic' must be true or false, got {periodic!r}")
    interpolation = doc.get("interpolation", "quadratic")
    if not isinstance(interpolation, str):
        raise TableError(f"{source}: 'interpolation' must be one of {', '.join(INTERPOLATIONS)}, got {interpolation!r}")
    metrics = doc.get("metrics")
    if metrics is not None and not isinstance(metrics, Mapping):
        raise TableError(f"{source}: 'metrics' must be a mapping, got {metrics!r}")
    data = np.asarray(rows, dtype=float).reshape(-1, 3)
    amplitude = doc.get("amplitude")
    return TableExcitation(
        frequency=finite_number(doc["frequency"], f"{source}: 'frequency'", TableError), t=data[:, 0], u=data[:, 1:],
        amplitude=None if amplitude is None else finite_number(amplitude, f"{source}: 'amplitude'", TableError),
        interpolation=interpolation, periodic=periodic,
    ).validated(source)


def save_table(path: str | Path, excitation: TableExcitation, metrics: Mapping[str, Any] | None = None) -> None:
    """Write a table file (module docstring), with optional solve metrics."""
    doc: dict[str, Any] = {"frequency": float(excitation.frequency)}
    if excitation.amplitude is not None:
        doc["amplitude"] = float(excitation.amplitude)
    doc["periodic"] = bool(excitation.periodic)
    doc["interpolation"] = excitation.interpolation
    doc["columns"] = list(COLUMNS)
    doc["table"] = [[float(t), float(uf), float(ue)] for t, (uf, ue) in zip(excitation.t, excitation.u, strict=True)]
    if metrics:
        doc["metrics"] = dict(metrics)
    how = "linearly" if excitation.interpolation == "linear" else "quadratically in triples of rows"
    Path(path).write_text(
        f"# finger_tap excitation table: rows [t (s), u_flexor, u_extensor], interpolated {how}, "
        "clipped to [0, 1]\n" + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=100)
    )


def load_excitation(path: str | Path, order: int | None = None) -> Excitation | TableExcitation:
    """Read either excitation file, told apart by its content: a table (a ``table`` key) or coefficients.

    ``order`` is the Fourier order a coefficient file must have (None: any).
    """
    return read_excitation_file(path, order)[0]


def read_excitation_file(path: str | Path, order: int | None = None
                         ) -> tuple[Excitation | TableExcitation, State | None]:
    """:func:`load_excitation`, with a coefficient file's optional start state at phase 0 (a table has none)."""
    doc = read_yaml(path, "coefficient file", CoefficientError)  # as --coefficients names either file
    if is_table_document(doc):
        return table_from_mapping(doc, str(path)), None
    return excitation_from_mapping(doc, order, str(path)), start_from_mapping(doc, str(path))
