"""Step-refinement study of the integrator: error of theta against a fine reference."""

from __future__ import annotations

import numpy as np

from finger_tap.model.excitation import Excitation
from finger_tap.model.parameters import Parameters
from finger_tap.model.simulation import simulate

#: Steps compared (s), halving from 1 ms; the reference uses 1/64 ms.
STEPS = (1e-3, 5e-4, 2.5e-4, 1.25e-4)
REFERENCE_STEP = 1e-3 / 64


def step_refinement(params: Parameters, excitation: Excitation, steps=STEPS, reference_step=REFERENCE_STEP,
                    dt_out: float = 1e-3) -> list[dict[str, float]]:
    """Rows of (step [s], max |theta - theta_ref| [rad], |J - J_ref|, observed order) for each step.

    Outputs are compared on a common ``dt_out`` grid (every compared step divides it).
    The observed order is log2 of the error ratio to the previous (twice larger) step.
    """
    def run(h: float):
        return simulate(params.replace(**{"simulation.time_step": h}), excitation, dt_out=dt_out)

    ref = run(reference_step)
    rows: list[dict[str, float]] = []
    for h in steps:
        tr = run(h)
        err = float(np.abs(tr.theta - ref.theta).max())
        order = float(np.log2(rows[-1]["theta_error"] / err)) if rows else float("nan")
        rows.append({"step": h, "theta_error": err, "cost_error": abs(tr.cost - ref.cost), "order": order})
    return rows


def format_table(rows: list[dict[str, float]]) -> str:
    """Markdown table of :func:`step_refinement` rows."""
    lines = ["| step (ms) | max abs theta error (rad) | abs J error | observed order |", "|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['step'] * 1e3:g} | {r['theta_error']:.2e} | {r['cost_error']:.2e} | {r['order']:.2f} |")
    return "\n".join(lines)
