"""Step-refinement study of the integrator: error of theta against a fine reference."""

from __future__ import annotations

import numpy as np

from finger_tap.model.excitation import Excitation
from finger_tap.model.plant import Plant
from finger_tap.model.simulation import Reference, simulate
from finger_tap.model.state import State

#: Steps compared (s), halving from 1 ms; the reference uses 1/64 ms.
STEPS = (1e-3, 5e-4, 2.5e-4, 1.25e-4)
REFERENCE_STEP = 1e-3 / 64


def step_refinement(plant: Plant, excitation: Excitation, start: State, t_end: float, reference: Reference,
                    steps=STEPS, reference_step=REFERENCE_STEP, dt_out: float = 1e-3) -> list[dict[str, float | None]]:
    """Rows of (step [s], max |theta - theta_ref| [rad], cost error, observed order) for each step.

    The cost error is the larger of |J1 - J1_ref| and |J2 - J2_ref| (so it bounds |J - J_ref|
    for any effort weight). Outputs are compared on a common ``dt_out`` grid (every compared
    step divides it). The observed order is log2 of the error ratio to the previous (twice
    larger) step (None for the first).
    """
    def run(h: float):
        return simulate(plant.replace(**{"simulation.time_step": h}), excitation, start, t_end, dt_out, reference)

    ref = run(reference_step)
    rows: list[dict[str, float | None]] = []
    for h in steps:
        tr = run(h)
        err = float(np.abs(tr.theta - ref.theta).max())
        order = float(np.log2(rows[-1]["theta_error"] / err)) if rows else None
        cost_error = max(abs(tr.effort - ref.effort), abs(tr.tracking - ref.tracking))
        rows.append({"step": h, "theta_error": err, "cost_error": cost_error, "order": order})
    return rows


def format_table(rows: list[dict[str, float | None]]) -> str:
    """Markdown table of :func:`step_refinement` rows."""
    lines = ["| step (ms) | max abs theta error (rad) | J1, J2 error | observed order |", "|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['step'] * 1e3:g} | {r['theta_error']:.2e} | {r['cost_error']:.2e} | "
                     + ("-" if r["order"] is None else f"{r['order']:.2f}") + " |")
    return "\n".join(lines)
