"""REPORT.md's steady-state section and its figure, from study.json's ``steady`` entry.

The question it answers: up to which frequency does a steady tapping rhythm exist (a periodic
optimum whose excitations stay below saturation) and is it self-stabilizing (its largest
|Floquet multiplier| below 1: the muscles' own properties pull a perturbed cycle back, with no
feedback), against the paper's ~6 Hz from the transient problem.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from finger_tap.optim.criteria import SATURATION, saturated
from finger_tap.optim.figures import plt
from finger_tap.optim.records import StudyResults
from finger_tap.optim.steady_records import SteadyRecord

#: The figure's file name.
FIGURE = "steady_state.png"
#: Windows of the 60 s play judged "steady" in the table: from this many s on.
LATE = 30


def limits(records: Sequence[SteadyRecord]) -> tuple[float | None, float | None]:
    """(highest frequency up to which every periodic optimum is unsaturated; the same, unsaturated and stable), Hz;
    None where the first frequency already fails."""
    unsaturated = stable = None
    for r in records:
        if saturated(r.max_u):
            break
        unsaturated = r.frequency
    for r in records:
        if saturated(r.max_u) or not r.stable:
            break
        stable = r.frequency
    return unsaturated, stable


def section(results: StudyResults) -> list[str]:
    """REPORT.md's steady-state section (no lines when the study has none)."""
    part = results.steady
    if part is None or not part.records:
        return []
    records = part.records
    unsaturated, stable = limits(records)
    out = ["## Steady-state tapping: periodic optima and their stability", "",
           "The sweep's optima are planned for three cycles from theta_d(0), theta_d'(0); played on, open loop, "
           "they settle on another cycle. Here each frequency's *periodic* optimum: the 30 coefficients and the "
           "start state of a cycle that repeats (all six states, to the stated tolerance), J its cost over one "
           "period (docs/STEADY_STATE.md). Its stability: the largest |Floquet multiplier| (eigenvalue of the "
           "one-period map's Jacobian, exact for the integrator's map); below 1 the rhythm recovers from a small "
           "perturbation by the muscles' own properties, shrinking by that factor per period. "
           f"Figure: [{FIGURE}]({FIGURE}).", "",
           "| f (Hz) | J transient | J periodic | periodic / transient | J the transient settles at | "
           "largest abs multiplier | recovery (s) | max u flex | max u ext | 60 s play: transient RMS "
           f"from {LATE} s (deg) | periodic RMS, worst window (deg) | solve (s) |",
           "|" + "---|" * 12]
    for r in records:
        transient_late = max(r.transient_rms_deg[LATE:]) if len(r.transient_rms_deg) > LATE else float("nan")
        out.append(f"| {r.frequency:g} | {r.transient_cost:.4g} | {r.J:.4g} | {r.J / r.transient_cost:.3f} | "
                   f"{r.settled_cost:.4g} | {r.largest_multiplier:.4f} | "
                   f"{r.recovery_time:.2f} | {r.max_u_flexor:.3f} | {r.max_u_extensor:.3f} | "
                   f"{transient_late:.3f} | {max(r.periodic_rms_deg):.3f} | {r.solve_seconds:.1f} |")
    last = records[-1]
    end = ("the steady sweep reached its last frequency" if not (saturated(last.max_u) or not last.stable)
           else f"the sweep stopped at {last.frequency:g} Hz, where the cycle "
           + ("saturates" if saturated(last.max_u) else "is no longer stable"))
    out += ["", f"- A steady tapping rhythm with unsaturated excitations (max u < {SATURATION:g}) exists up to "
            + (f"**{unsaturated:g} Hz**" if unsaturated is not None else "no frequency of the sweep")
            + "; it is self-stabilizing (largest |multiplier| < 1) at every frequency up to "
            + (f"**{stable:g} Hz**" if stable is not None else "none") + f" ({end}). The paper's limit from the "
            "transient problem: about 6 Hz.",
            f"- Periodic against transient cost: {_ratio_range(records)}. The transient optimum, played on, "
            f"settles at a J {_settled_range(records)} times its planned one: the 3-cycle cost is no steady "
            "rhythm's.",
            "- The 60 s columns: open-loop tracking RMS per 1 s window, the transient optimum from the task's start "
            f"(worst window from {LATE} s on) and the periodic optimum from its own start (worst of all 60)."]
    return [*out, ""]


def _ratio_range(records: Sequence[SteadyRecord]) -> str:
    ratios = np.array([r.J / r.transient_cost for r in records])
    return f"J periodic / J transient from {ratios.min():.3f} to {ratios.max():.3f}"


def _settled_range(records: Sequence[SteadyRecord]) -> str:
    ratios = np.array([r.settled_cost / r.transient_cost for r in records if r.settled_cost > 0])
    return f"{ratios.min():.2g} to {ratios.max():.2g}" if ratios.size else "(no settled cycle found)"


def draw(results: StudyResults, out: Path) -> dict[str, str]:
    """The figure (costs; multipliers against frequency), written to ``out``; {title: file name}."""
    part = results.steady
    if part is None or not part.records:
        return {}
    records = part.records
    f = [r.frequency for r in records]
    fig, (costs, multipliers) = plt.subplots(1, 2, figsize=(11, 4.2))
    costs.semilogy(f, [r.transient_cost for r in records], "o-", color="k", label="transient (3 cycles)")
    costs.semilogy(f, [r.J for r in records], "s-", color="tab:blue", label="periodic (steady cycle)")
    settled = [(r.frequency, r.settled_cost) for r in records if r.settled_cost > 0]
    if settled:
        costs.semilogy(*zip(*settled, strict=True), "^--", color="tab:red", label="transient optimum, settled")
    costs.set(xlabel="tapping frequency (Hz)", ylabel="J", title="optimal cost: transient and steady")
    costs.legend()
    multipliers.plot(f, [r.largest_multiplier for r in records], "s-", color="tab:blue", label="periodic optimum")
    multipliers.plot(f, [r.settled_multiplier for r in records], "^--", color="tab:red",
                     label="transient optimum's settled cycle")
    multipliers.axhline(1.0, color="0.5", lw=1)
    multipliers.set(xlabel="tapping frequency (Hz)", ylabel="largest |Floquet multiplier|",
                    title="stability of the cycle (< 1: self-stabilizing)")
    multipliers.legend()
    fig.tight_layout()
    fig.savefig(out / FIGURE, dpi=110)
    plt.close(fig)
    return {"Steady state: transient and periodic cost, Floquet multipliers": FIGURE}
