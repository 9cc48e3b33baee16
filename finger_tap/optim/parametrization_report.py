"""REPORT.md's section on the parametrization (Fourier series against free excitations) and its figure.

Everything here is computed from study.json's ``parametrization`` entry
(:mod:`finger_tap.optim.parametrization_study`) and the sweep's cases. The maximum
tapping frequency of each parametrization is the study's own criteria
(:data:`~finger_tap.optim.criteria.CRITERIA`) applied to its records: a
:class:`~finger_tap.optim.parametrization_records.FreeRecord` has the fields they read.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Protocol

import numpy as np

from finger_tap.optim.criteria import CRITERIA, SATURATION
from finger_tap.optim.figures import MUSCLE_COLOURS, plt
from finger_tap.optim.parametrization_records import FreeRecord, ParametrizationResults, order_of
from finger_tap.optim.records import CaseRecord, StudyResults

#: The figure's file name.
FIGURE = "parametrization.png"
#: The frequency whose excitations the figure shows, Hz (if in the sweep; else the highest below it).
WAVEFORM_FREQUENCY = 6.0


class SweepRecord(Protocol):
    """What the criteria read of a record (both parametrizations' records have it)."""

    frequency: float
    amplitude: float
    J2: float
    rms_error_deg: float
    max_u_flexor: float
    max_u_extensor: float

    @property
    def max_u(self) -> float: ...


def best_fourier(results: StudyResults) -> list[CaseRecord]:
    """The sweep's Fourier optima, each replaced by the warm start's at its frequency where that is lower."""
    part = results.parametrization
    best = []
    for record in results.cases["sweep"]:
        warm = part.warm_start_at(record.frequency) if part else None
        best.append(warm.case if warm is not None and warm.case.J < record.J else record)
    return best


def limits(records: Sequence[SweepRecord]) -> dict[str, str]:
    """Each criterion's maximum tapping frequency on a sweep, as text: ">= f" when never failed within it."""
    out = {}
    for c in CRITERIA:
        value = c.rule(records)
        at_end = bool(records) and value == records[-1].frequency
        out[c.name] = "none" if value is None else f"{'>= ' if at_end else ''}{value:g}"
    return out


def equal_cost_frequency(free: Sequence[FreeRecord], J: float) -> float | None:
    """The lowest frequency (Hz) at which the free optimum's J reaches ``J``: log J interpolated linearly in
    frequency between neighbouring free records; None if no neighbours bracket it."""
    for a, b in itertools.pairwise(free):
        if a.J <= J <= b.J and a.J < b.J:
            return a.frequency + (b.frequency - a.frequency) * math.log(J / a.J) / math.log(b.J / a.J)
    return None


def _pair(a: float, b: float, digits: int = 3) -> str:
    return f"{a:.{digits}f} / {b:.{digits}f}"


def _flag(record: FreeRecord) -> str:
    return "" if record.converged else " (*)"


def _reach_text(reach: float | None, J: float, free: Sequence[FreeRecord]) -> str:
    if reach is not None:
        return f"{reach:.2f}"
    return "above the free sweep" if J > max(r.J for r in free) else "below the free sweep"


def comparison_table(fourier: Sequence[CaseRecord], part: ParametrizationResults) -> list[str]:
    """Per frequency: both J, their ratio, the equal-cost frequency, both muscles' peaks, rms errors, the free
    solve's convergence."""
    lines = ["| f (Hz) | J Fourier | J free | free / Fourier | free reaches the Fourier J at (Hz) | "
             "max u flexor (Fourier / free) | max u extensor (Fourier / free) | rms error deg (Fourier / free) | "
             "free: IPOPT, mesh test, intervals, iterations | free: max abs dtheta to the replay, at the "
             "simulator's step / at 1/20 of it (rad) | free solve (s) |", "|" + "---|" * 11]
    for r in fourier:
        free = part.free_at(r.frequency)
        if free is None:
            continue
        reach = equal_cost_frequency(part.free, r.J)
        lines.append(
            f"| {r.frequency:g} | {r.J:.4g} | {free.J:.4g}{_flag(free)} | {free.J / r.J:.3f} | "
            f"{_reach_text(reach, r.J, part.free)} | "
            f"{_pair(r.max_u_flexor, free.max_u_flexor)} | {_pair(r.max_u_extensor, free.max_u_extensor)} | "
            f"{_pair(r.rms_error_deg, free.rms_error_deg, 2)} | {free.ipopt_status}, "
            f"{'passed' if free.mesh_converged else 'FAILED'}, {free.intervals}, {free.iterations} | "
            f"{free.max_theta_difference:.1e} / {free.max_theta_difference_fine_step:.1e} | "
            f"{free.solve_seconds:.1f} |")
    return lines


def limit_lines(fourier: Sequence[CaseRecord], free: Sequence[FreeRecord], base_order: int) -> list[str]:
    """The criteria's maximum tapping frequency for both parametrizations, and what the difference means."""
    f_limits, free_limits = limits(fourier), limits(free)
    lines = [f"| criterion | Fourier, order {base_order} (Hz) | free (Hz) |", "|---|---|---|"]
    lines += [f"| {c.name} | {f_limits[c.name]} | {free_limits[c.name]} |" for c in CRITERIA]
    lines += ["", ">= marks a criterion never failed within the sweep: the limit is at or beyond its last frequency."]
    return lines


def attribution_lines(fourier: Sequence[CaseRecord], free: Sequence[FreeRecord], base_order: int) -> list[str]:
    """How much of the Fourier optimum's cost, and of its frequency, is the parametrization's."""
    saturating = next((r for r in fourier if r.max_u >= SATURATION), None)
    anchor = saturating or fourier[-1]
    free_anchor = next((r for r in free if math.isclose(r.frequency, anchor.frequency)), None)
    if free_anchor is None:
        return []
    share = free_anchor.J / anchor.J
    reach = equal_cost_frequency(free, anchor.J)
    first_free_saturating = next((r for r in free if r.max_u >= SATURATION), None)
    where = (f"at {anchor.frequency:g} Hz, the first sweep frequency where the Fourier optimum saturates a muscle "
             f"(max u >= {SATURATION:g})" if saturating else f"at {anchor.frequency:g} Hz, the sweep's last "
             "frequency (the Fourier optimum saturates no muscle within the sweep)")
    text = [f"**Muscles or parametrization.** {where[0].upper()}{where[1:]}, the free optimum costs "
            f"{share:.0%} of the Fourier optimum's J: {1 - share:.0%} of that cost is the parametrization's, the rest "
            "is what the muscles cost with any excitation (the same model, the same bounds)."]
    if reach is not None:
        text.append(f"At equal cost the free excitations tap at {reach:.2f} Hz: the parametrization costs "
                    f"{reach - anchor.frequency:.2f} Hz of tapping frequency there.")
    elif anchor.J > max(r.J for r in free):
        text.append("At equal cost the free excitations would tap faster than the sweep's last frequency.")
    pairs = [(r, g) for r in fourier for g in free if math.isclose(r.frequency, g.frequency)]
    if len(pairs) > 1:
        text.append(f"Over the sweep free / Fourier goes from {pairs[0][1].J / pairs[0][0].J:.2f} at "
                    f"{pairs[0][0].frequency:g} Hz to {pairs[-1][1].J / pairs[-1][0].J:.2f} at "
                    f"{pairs[-1][0].frequency:g} Hz (table above).")
    early = first_free_saturating
    if early is not None and (saturating is None or early.frequency < saturating.frequency):
        same = next(r for r in fourier if math.isclose(r.frequency, early.frequency))
        tracking = ("tracking better" if early.rms_error_deg < same.rms_error_deg else "tracking no better")
        text.append(f"The free optimum saturates a muscle from {early.frequency:g} Hz, below the Fourier one, "
                    f"{tracking} there (rms error {early.rms_error_deg:.2f} against {same.rms_error_deg:.2f} deg): "
                    f"it drives the muscle in short bursts at u = 1 that a {base_order}-harmonic series cannot "
                    "form. For free excitations, saturation says how the optimum uses the muscle rather than where "
                    "tracking fails; the tracking criteria are the ones that bear on the muscles' own limit.")
    return [" ".join(text)]


def order_lines(results: StudyResults, part: ParametrizationResults) -> list[str]:
    """J of the Fourier optimum against its order at the order study's frequencies, with the free optimum's."""
    base = part.plan["base_order"]
    orders = sorted({*part.plan["orders"], base})
    lines = ["| f (Hz) | " + " | ".join(f"K = {k}" for k in orders) + " | free | highest K / free |",
             "|" + "---|" * (len(orders) + 3)]
    for f in part.plan["order_frequencies"]:
        by_order = {k: part.order_at(f, k) for k in orders}
        by_order[base] = results.at("sweep", f)
        free = part.free_at(f)
        if free is None or any(r is None for r in by_order.values()):
            continue
        top = by_order[orders[-1]]
        lines.append(f"| {f:g} | " + " | ".join(f"{by_order[k].J:.4g}" for k in orders)
                     + f" | {free.J:.4g}{_flag(free)} | {top.J / free.J:.3f} |")
    lines += ["", f"K = {base} is the sweep's optimum (the study's budget); the other orders are solved with the "
              "quick budget (one start, 140 CMA-ES evaluations, 3 SQP rounds), each continued from its neighbour "
              f"order's optimum (above {base}: the next lower one with zero harmonics added, so J cannot rise but "
              "by the repair onto the finer grid; below: the next higher one truncated)."]
    return lines


def warm_start_lines(results: StudyResults, part: ParametrizationResults) -> list[str]:
    """The Fourier solve from the projected free optimum against the sweep's."""
    lines = ["| f (Hz) | J sweep (from neighbours) | J of the projection itself | J of the feed-forward guess | "
             "J from the projection | lower? | solve (s) |", "|---|---|---|---|---|---|---|"]
    for w in part.warm_starts:
        sweep = results.at("sweep", w.frequency)
        lines.append(f"| {w.frequency:g} | {sweep.J:.4g} | {w.J_projection:.4g} | {w.J_feedforward:.4g} | "
                     f"{w.case.J:.4g} | {'yes: used' if w.case.J < sweep.J else 'no'} | {w.case.solve_seconds:.1f} |")
    lines += ["", "The projection is the least-squares Fourier series (order K) of the free optimum over its 3 "
              "cycles, repaired onto [0, 1]; the solve starts from it alone (no feed-forward guess), with the quick "
              "budget (docs/COLLOCATION.md has the default budget's)."]
    if all(w.J_projection > w.J_feedforward for w in part.warm_starts):
        lines[-1] += (" As one more candidate beside the usual ones it would change nothing here: the solve searches "
                      "from its best candidate, and the projection's own J is above the feed-forward guess's at "
                      "every frequency (open loop, its small torque errors drift the finger over 3 cycles).")
    return lines


def convergence_lines(results: StudyResults, part: ParametrizationResults) -> list[str]:
    """Convergence, mesh, scaling and timing of the comparison's solves."""
    mesh = part.plan["mesh"]
    bad = [r for r in part.free if not r.converged]
    worst = max(part.free, key=lambda r: abs(r.J / r.J_collocation - 1.0))
    fourier = [*part.orders, *(w.case for w in part.warm_starts)]
    free_s = sum(r.solve_seconds for r in part.free)
    fourier_s = sum(r.solve_seconds for r in fourier)
    lines = [
        f"Free solves: Hermite-Simpson collocation, IPOPT with exact derivatives (CasADi), states and controls "
        f"scaled to O(1); uniform meshes from {mesh['first']} to at most {mesh['finest']} intervals per period, "
        f"refined until J changes by less than {mesh['tolerance']:g} and the collocation is within "
        f"{mesh['theta_tolerance']:g} rad of the simulator's fine-step replay. J is always the replay's (the "
        f"simulator at its own step). {len(part.free) - len(bad)} of {len(part.free)} converged (IPOPT "
        "Solve_Succeeded on the last mesh and the refinement test passed)"
        + (": the others are marked (*), their numbers are those of the last mesh allowed: "
           + ", ".join(f"{r.frequency:g} Hz ({r.ipopt_status}, mesh test "
                       f"{'passed' if r.mesh_converged else 'failed'})" for r in bad) if bad else "") + ". "
        f"The replay's J and the collocation's differ by at most {abs(worst.J / worst.J_collocation - 1.0):.1%} "
        f"({worst.frequency:g} Hz); where the replay at the simulator's step is further from the collocation "
        "than at 1/20 of it (table above), the difference is the simulator's step error, not the collocation's.",
        "",
        f"Fourier solves of the order study and the warm starts: {len(fourier)}, the largest excursion of u "
        f"outside [0, 1] on the fine check grid {max((r.constraint_violation for r in fourier), default=0.0):.1e}.",
        "",
        f"Wall time on the machine that ran the study: free solves {free_s:.0f} s, Fourier solves of the order "
        f"study and the warm starts {fourier_s:.0f} s, {free_s + fourier_s:.0f} s in all.",
    ]
    if part.plan["quick"]:
        lines += ["", "Quick study: coarse meshes (the refinement test cannot pass on them), few orders: a smoke "
                  "run of the pipeline, not a measurement."]
    return lines


def section(results: StudyResults) -> list[str]:
    """REPORT.md's parametrization section (no lines when the study has no comparison)."""
    part = results.parametrization
    if part is None or not part.free:
        return []
    fourier = best_fourier(results)
    free = part.free
    base = part.plan["base_order"]
    complete = len(free) == len(part.plan["frequencies"])
    used = [w.frequency for w in part.warm_starts if w.case.J < results.at("sweep", w.frequency).J]
    out = ["## Parametrization: Fourier series against free excitations", "",
           f"The same problem both ways (3 cycles from the task's start, the same J and bounds): the sweep's order-"
           f"{base} Fourier optima" + (f" (at {', '.join(f'{f:g}' for f in used)} Hz the warm start's, lower)"
                                       if used else "")
           + " against excitations free in time (direct collocation, replayed by the simulator; "
           f"docs/COLLOCATION.md). Figure: [{FIGURE}]({FIGURE}).", ""]
    out += comparison_table(fourier, part)
    out += [""]
    if complete:
        out += [*limit_lines(fourier, free, base), "", *attribution_lines(fourier, free, base), ""]
    else:
        out += [f"The free sweep is incomplete ({len(free)} of {len(part.plan['frequencies'])} frequencies): no "
                "maximum tapping frequency from it.", ""]
    if part.orders:
        out += ["### Fourier order", "", *order_lines(results, part), ""]
    if part.warm_starts:
        out += ["### The free optimum as the Fourier solve's start", "", *warm_start_lines(results, part), ""]
    out += ["### Convergence, mesh and timing", "", *convergence_lines(results, part), ""]
    return out


def draw(results: StudyResults, out: Path) -> dict[str, str]:
    """The comparison's figure, written to ``out``; {title: file name} (empty without a comparison)."""
    part = results.parametrization
    if part is None or not part.free:
        return {}
    fourier = best_fourier(results)
    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    _costs(axes[0, 0], fourier, part.free)
    _peaks(axes[0, 1], fourier, part.free)
    _orders(axes[1, 0], results, part)
    _waveforms(axes[1, 1], fourier, part)
    fig.tight_layout()
    fig.savefig(out / FIGURE, dpi=110)
    plt.close(fig)
    return {"Parametrization: Fourier series against free excitations": FIGURE}


def _costs(ax, fourier: Sequence[CaseRecord], free: Sequence[FreeRecord]) -> None:
    ax.semilogy([r.frequency for r in fourier], [r.J for r in fourier], "o-", color="k", label="Fourier")
    ax.semilogy([r.frequency for r in free], [r.J for r in free], "s--", color="tab:green", label="free")
    bad = [r for r in free if not r.converged]
    if bad:
        ax.semilogy([r.frequency for r in bad], [r.J for r in bad], "x", color="tab:red", ms=10,
                    label="free, not converged")
    ax.set(xlabel="tapping frequency (Hz)", ylabel="J", title="optimal cost")
    ax.legend()


def _peaks(ax, fourier: Sequence[CaseRecord], free: Sequence[FreeRecord]) -> None:
    for muscle, colour in MUSCLE_COLOURS.items():
        ax.plot([r.frequency for r in fourier], [getattr(r, f"max_u_{muscle}") for r in fourier], "o-",
                color=colour, label=f"{muscle}, Fourier")
        ax.plot([r.frequency for r in free], [getattr(r, f"max_u_{muscle}") for r in free], "s--",
                color=colour, label=f"{muscle}, free")
    ax.axhline(SATURATION, color="grey", lw=0.8)
    ax.set(xlabel="tapping frequency (Hz)", ylabel="peak excitation", title="peak excitation", ylim=(0, 1.05))
    ax.legend(fontsize=8)


def _orders(ax, results: StudyResults, part: ParametrizationResults) -> None:
    base = part.plan["base_order"]
    for i, f in enumerate(part.plan["order_frequencies"]):
        records = sorted([*(r for r in part.orders if math.isclose(r.frequency, f)), results.at("sweep", f)],
                         key=order_of)
        colour = f"C{i}"
        ax.semilogy([order_of(r) for r in records], [r.J for r in records], "o-", color=colour, label=f"{f:g} Hz")
        free = part.free_at(f)
        if free is not None:
            ax.axhline(free.J, color=colour, ls="--", lw=1)
    ax.axvline(base, color="grey", lw=0.8)
    ax.set_xticks(sorted({*part.plan["orders"], base}))
    ax.set(xlabel="Fourier order K", ylabel="J", title="Fourier optimum against order (dashed: free)")
    if part.plan["order_frequencies"]:
        ax.legend()


def _waveforms(ax, fourier: Sequence[CaseRecord], part: ParametrizationResults) -> None:
    pairs = [(r, part.free_at(r.frequency)) for r in fourier if part.free_at(r.frequency) is not None]
    below = [p for p in pairs if p[0].frequency <= WAVEFORM_FREQUENCY + 1e-9] or pairs
    record, free = below[-1]
    t = np.asarray(free.t)
    u = record.excitation().evaluate(t)
    for m, (muscle, colour) in enumerate(MUSCLE_COLOURS.items()):
        ax.plot(t, u[:, m], color=colour, label=f"{muscle}, Fourier")
        ax.plot(t, getattr(free, f"u_{muscle}"), "--", color=colour, label=f"{muscle}, free")
    ax.set(xlabel="t (s)", ylabel="u", title=f"excitations at {record.frequency:g} Hz", ylim=(0, 1.05))
    ax.legend(fontsize=8)
