"""results/REPORT.md: the figures, the cases, and the paper's claims checked one by one."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from finger_tap.model import Plant
from finger_tap.optim.criteria import KNEE_LEVEL, SATURATION, hinge_fit, j2_knee_estimate, log_j2, saturated
from finger_tap.optim.parametrization_report import section as parametrization_section
from finger_tap.optim.records import GROUPS, CaseRecord, CriterionValue, StudyResults
from finger_tap.optim.steady_report import section as steady_section

#: The explanations that follow the tables (the modelling choices behind the differences).
NOTES = """\
## Where finger_tap differs from the paper, and why

The claim table above is computed from study.json; this section explains the rows that differ and
the modelling choices (MODEL.md sections 2 and 6: not given by the paper, ours) that drive them.

* **Fibre shortening speed (117 mm/s at 6 Hz).** 117 mm/s is exactly the musculotendon *path* speed
  r A 2 pi f = 0.01 x 0.31 x 2 pi x 6 = 0.117 m/s, i.e. the fibre speed of a rigid tendon. finger_tap's
  tendon is compliant (Thelen 2003, eps0 = 0.04 on a 0.15 m slack length: 6 mm of stretch at F_max,
  twice the 3.1 mm path excursion), so the fibre speed is the path speed minus the tendon's stretch
  rate; it is reported as the largest |v_ce| of either muscle over the last period. The tendon slack
  length and the path length at theta = 0 are our defaults (MODEL.md section 2); a stiffer or shorter
  tendon moves the fibre speed toward the path speed.
* **How fast tracking degrades after saturation.** The paper describes a marked worsening beyond
  6-6.5 Hz. In finger_tap, once the extensor saturates the optimizer keeps tracking by shifting work
  in time (earlier, longer extensor bursts; more flexor braking): the rms error grows smoothly, and
  the tracking share (1 - mu) J2 / J changes little (see Fig. 4 and the sweep table). Where the
  tracking-error criterion (10 % of the amplitude) is never failed within the sweep, the saturation
  criterion locates the limit (the headline; the knee of J2, a fit to a cost that varies between
  starts, is reported with its interval and decides no verdict). Drivers: the initial state
  (ours: theta_d(0), a = u(0), static fibres), the tendon compliance above (a compliant tendon
  stores and returns energy, which helps at high frequency), and the optimizer itself (the
  paper's GA + fmincon may have stopped at a higher local minimum; the problem has many, see
  docs/OPTIMIZATION.md).
* **Small amplitude.** At 25 % of the amplitude every torque the muscles must give is about a
  quarter (inertia and the oscillating part of gravity scale with A), so the excitations needed stay
  far from saturation; the 6 Hz attenuation of activation dynamics (0.63) is made up by a larger
  excitation swing, and the optimizer keeps doing so until u would have to exceed 1. That is why
  finger_tap finds no limit within the sweep, while the paper reports one near 7.5 Hz (it does not
  state its criterion there); the limit finger_tap would find lies where the excitation saturates.
* **Activation dynamics.** Identical law (MODEL.md section 4), identical numbers at the paper's
  operating point; the response depends on the operating point because the time constant depends
  on a and on the sign of u - a.
* **Mass sensitivity.** With half the mass and inertia the extensor needs about half the excitation
  (gravity and inertia torques both halve); the flexor's idle force at a_min (0.01 x 310.5 N x
  0.01 m = 0.031 N m, about the finger's own gravity torque of 0.028 N m) does not halve, so the
  ratio is not exactly one half.
* **Solver.** CMA-ES on the waveform shape plus Gauss-Newton-scaled SLSQP instead of a GA plus
  fmincon (docs/OPTIMIZATION.md says why). J_spread and starts per case are in the tables;
  solve_seconds are the wall times of the machine that ran the study, with whatever else it ran.
"""


#: The verdicts a claim row can have: "undetermined" where the study's numbers cannot decide.
AGREES, DIFFERS, UNDETERMINED = "agrees", "differs", "undetermined"
#: The specific-tension row: J2 at the highest tension at most this fraction of J2 at the lowest.
TENSION_J2_FALL = 0.9


@dataclass(frozen=True)
class Claim:
    """One row of the claim table: what the paper says, what finger_tap finds, the rule and its verdict."""

    claim: str
    paper: str
    finding: str
    rule: str
    verdict: str


def _fmt(v: Any) -> str:
    if v is None:
        return "none"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _limit(entry: CriterionValue, small: bool = False) -> str:
    """A criterion's value, as ">= f" when it is only the sweep's end."""
    value = _fmt(entry.value_small_amplitude if small else entry.value)
    return f">= {value}" if (entry.at_sweep_end_small_amplitude if small else entry.at_sweep_end) else value


def _table(records: list[CaseRecord], columns: tuple[str, ...] = CaseRecord.COLUMNS) -> str:
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(_fmt(getattr(r, c)) for c in columns) + " |" for r in records]
    return "\n".join(lines)


def _criteria_text(results: StudyResults, small: bool = False) -> str:
    return ", ".join(f"{k}: {_limit(v, small)} Hz" for k, v in results.max_tapping_frequency.items())


def _verdict(ok: bool) -> str:
    return AGREES if ok else DIFFERS


def _knee_text(records: list[CaseRecord]) -> str:
    estimate = j2_knee_estimate(records)
    if estimate is None:
        return "no knee of log10 J2 (none significant inside the sweep)"
    return f"knee of log10 J2 at {estimate.knee:.2f} Hz ({estimate.low:.2f}-{estimate.high:.2f} Hz)"


def claim_maximum_frequency(results: StudyResults, plant: Plant) -> Claim:
    entry = results.max_tapping_frequency["unsaturated_excitation"]
    unsat = entry.value
    if entry.at_sweep_end:
        verdict = UNDETERMINED
    else:
        verdict = _verdict(unsat is not None and 5.5 <= unsat <= 6.5)
    return Claim("Maximum tapping frequency", "about 6 Hz (experiments 6.25-6.6 Hz)", _criteria_text(results),
                 "unsaturated_excitation (the headline criterion) in 5.5-6.5 Hz; undetermined when it is the "
                 "sweep's end", verdict)


def claim_extensor_saturates(results: StudyResults, plant: Plant) -> Claim:
    first = next((r.frequency for r in results.cases["sweep"] if saturated(r.max_u_extensor)), None)
    return Claim("Extensor saturates (u_ext = 1)", "at about 6.5 Hz",
                 f"first sweep frequency with saturated max u_ext: {_fmt(first)} Hz",
                 f"first sweep frequency with max u_ext >= {SATURATION:g} in 6-7 Hz",
                 _verdict(first is not None and 6.0 <= first <= 7.0))


def claim_tracking_knee(results: StudyResults, plant: Plant) -> Claim:
    sweep = results.cases["sweep"]
    first = next((r.frequency for r in sweep if saturated(r.max_u_extensor)), None)
    rule = (f"two lines fitted to log10 J2 against frequency, meeting at the first saturated frequency: the upper "
            f"one steeper (one-sided t test at {KNEE_LEVEL:g}); undetermined without two frequencies on each side")
    f, y = log_j2(sweep)
    if first is None or np.sum(f < first) < 2 or np.sum(f > first) < 2:
        return Claim("Tracking worsens faster beyond saturation", "slope change of log J2 after 6-6.5 Hz",
                     f"first saturated frequency {_fmt(first)} Hz; " + _knee_text(sweep), rule, UNDETERMINED)
    fit = hinge_fit(f, y, first)
    return Claim("Tracking worsens faster beyond saturation", "slope change of log J2 after 6-6.5 Hz",
                 f"slope of log10 J2 {fit.slope:.3f} per Hz below {first:g} Hz, {fit.slope + fit.slope_change:.3f} "
                 f"above (change {fit.slope_change:.3f} +/- {fit.slope_change_se:.3f}); " + _knee_text(sweep),
                 rule, _verdict(fit.steeper()))


def claim_two_hertz(results: StudyResults, plant: Plant) -> Claim | None:
    r2 = results.at("sweep", 2.0)
    if r2 is None:
        return None
    ratio = r2.mean_a_extensor / max(r2.mean_a_flexor, 1e-12)
    return Claim("2 Hz: extensor does most of the work, flexor nearly silent", "qualitative",
                 f"rms error {r2.rms_error_deg:.3f} deg; mean a_ext {r2.mean_a_extensor:.4f} vs a_flex "
                 f"{r2.mean_a_flexor:.4f} (x{ratio:.1f}); max u_flex {r2.max_u_flexor:.3f}",
                 "mean a_ext more than twice mean a_flex at 2 Hz", _verdict(ratio > 2))


def claim_half_mass(results: StudyResults, plant: Plant) -> Claim | None:
    r2, m = results.at("sweep", 2.0), results.at("mass_50", 2.0)
    if m is None or r2 is None:
        return None
    ratio = m.max_u_extensor / r2.max_u_extensor
    return Claim("50 % mass and inertia at 2 Hz", "tracking as good, excitations roughly half",
                 f"rms error {m.rms_error_deg:.3f} vs {r2.rms_error_deg:.3f} deg; max u_ext {m.max_u_extensor:.3f} "
                 f"vs {r2.max_u_extensor:.3f} (x{ratio:.2f}); mean a_ext x{m.mean_a_extensor / r2.mean_a_extensor:.2f}",
                 "max u_ext at half mass 0.35-0.7 of the full mass's at 2 Hz", _verdict(0.35 <= ratio <= 0.7))


def claim_activation_response(results: StudyResults, plant: Plant) -> Claim | None:
    points = results.frequency_response
    op = next((p for p in points if p.c == 0.5 and p.A == 0.5), None)
    if op is None or op.bandwidth_3db_hz is None:
        return None
    ok = abs(op.bandwidth_3db_hz - 4.5) < 0.5 and abs(op.attenuation_6hz_db - 4.0) < 0.5
    others = "; ".join(f"c={p.c:g} A={p.A:g}: {_fmt(p.bandwidth_3db_hz)} Hz" for p in points if p is not op)
    return Claim("Activation dynamics: low-pass, -3 dB near 4.5 Hz, 4 dB (63 %) at 6 Hz", "4.5 Hz, 4 dB",
                 f"c = 0.5, A = 0.5: {op.bandwidth_3db_hz:.2f} Hz, {op.attenuation_6hz_db:.2f} dB "
                 f"({10 ** (-op.attenuation_6hz_db / 20):.0%}); other operating points: {others}",
                 "at c = 0.5, A = 0.5: bandwidth within 0.5 Hz of 4.5 Hz and attenuation within 0.5 dB of 4 dB",
                 _verdict(ok))


def claim_fiber_speed(results: StudyResults, plant: Plant) -> Claim | None:
    r6 = results.at("sweep", 6.0)
    if r6 is None:
        return None
    speed = r6.max_fiber_speed
    return Claim("Fibre shortening speed at about 6 Hz", "up to 117 mm/s (0.66 L_opt/s)",
                 f"max fibre speed {speed * 1e3:.0f} mm/s ({speed / plant.flexor.optimal_fiber_length:.2f} L_opt/s)",
                 "max fibre speed at 6 Hz in 80-160 mm/s", _verdict(0.08 <= speed <= 0.16))


def higher_limit(main: float | None, main_at_end: bool, small: float | None, small_at_end: bool) -> str:
    """Whether a limit ``small`` (Hz) lies above ``main`` (Hz); a value at its sweep's end is only a lower bound.

    None means the criterion fails at the sweep's first frequency (a limit below it).
    """
    if small is None:
        return UNDETERMINED if main is None else DIFFERS
    if main is None:
        return AGREES
    if small > main:
        return UNDETERMINED if main_at_end else AGREES
    return UNDETERMINED if small_at_end else DIFFERS


def claim_small_amplitude(results: StudyResults, plant: Plant) -> Claim | None:
    small = results.cases["small_amplitude"]
    if not small:
        return None
    entry = results.max_tapping_frequency["unsaturated_excitation"]
    verdict = higher_limit(entry.value, entry.at_sweep_end, entry.value_small_amplitude,
                           entry.at_sweep_end_small_amplitude)
    top = small[-1]
    return Claim("Small amplitude (25 %) reaches higher frequencies, activation dynamics the bottleneck",
                 "about 7.5 Hz, co-contraction",
                 _criteria_text(results, small=True)
                 + f"; at {top.frequency:g} Hz: rms {top.rms_error_deg:.2f} deg, max u flex {top.max_u_flexor:.2f}, "
                 f"ext {top.max_u_extensor:.2f}, mean a flex {top.mean_a_flexor:.3f}, ext {top.mean_a_extensor:.3f}",
                 "unsaturated_excitation of the small amplitude above the full amplitude's; undetermined when the "
                 "comparison rests on a sweep's end (a lower bound)", verdict)


def claim_specific_tension(results: StudyResults, plant: Plant) -> Claim | None:
    tension = results.cases["specific_tension"]
    if not tension:
        return None
    text = "; ".join(f"{r.frequency:g} Hz, {r.specific_tension:g} N/cm^2: J2 {r.J2:.3g}, rms "
                     f"{r.rms_error_deg:.2f} deg, max u_ext {r.max_u_extensor:.2f}" for r in tension)
    frequencies = sorted({r.frequency for r in tension})
    ends = [(min(rows, key=lambda r: r.specific_tension), max(rows, key=lambda r: r.specific_tension))
            for f in frequencies if len(rows := [r for r in tension if r.frequency == f]) > 1]
    if not ends:
        return Claim("Result depends on specific tension", "qualitative (15-100 N/cm^2 in the literature)", text,
                     "needs two tensions at a frequency", UNDETERMINED)
    falls = all(high.J2 <= TENSION_J2_FALL * low.J2 for low, high in ends)
    frees = any(saturated(low.max_u_extensor) and not saturated(high.max_u_extensor) for low, high in ends)
    return Claim("Result depends on specific tension", "qualitative (15-100 N/cm^2 in the literature)", text,
                 f"from the lowest to the highest tension J2 falls to at most {TENSION_J2_FALL:g} of its value at "
                 "every tension frequency, or the extensor stops saturating at one", _verdict(falls or frees))


#: The claim rows, in table order; each returns None when the study lacks its cases.
CLAIMS: tuple[Callable[[StudyResults, Plant], Claim | None], ...] = (
    claim_maximum_frequency, claim_extensor_saturates, claim_tracking_knee, claim_two_hertz, claim_half_mass,
    claim_activation_response, claim_fiber_speed, claim_small_amplitude, claim_specific_tension,
)


def claims(results: StudyResults, plant: Plant) -> list[Claim]:
    """The claim table, computed from the study results."""
    return [row for claim in CLAIMS if (row := claim(results, plant)) is not None]


def write_report(results: StudyResults, plant: Plant, figures: dict[str, str], path: Path) -> None:
    """Write REPORT.md from the study results and the figure file names (relative to the report)."""
    out = ["# finger_tap study report", "",
           "Generated by `finger-tap study` from `study.json`; every number below is recomputed from that file. "
           "Model and task: MODEL.md (Thelen 2003 muscles as in OpenSim 4.6, constant moment arms, "
           "tendon slack 0.15 m, fibre at optimal length at theta = 0, three cycles from theta_d(0) with "
           "a = u(0) and static fibres).", ""]
    plan = results.plan
    out += [f"Plan: sweep {plan['frequencies'][0]:g}-{plan['frequencies'][-1]:g} Hz "
            f"({len(plan['frequencies'])} frequencies), quick = {plan['quick']}, seed {plan['seed']}.", ""]
    out += ["## Claims of the paper against finger_tap", "",
            "| claim | paper | finger_tap | rule | verdict |", "|---|---|---|---|---|"]
    out += [f"| {c.claim} | {c.paper} | {c.finding} | {c.rule} | {c.verdict} |" for c in claims(results, plant)]
    out += ["", "## Maximum tapping frequency", "", "| criterion | definition | A = 0.31 rad | A = 25 % |",
            "|---|---|---|---|"]
    out += [f"| {k} | {v.definition} | {_limit(v)} | {_limit(v, small=True)} |"
            for k, v in results.max_tapping_frequency.items()]
    out += ["", ">= marks a criterion never failed within the sweep: the limit is at or beyond its last frequency."]
    out += ["", "## Figures", ""]
    out += [f"### {title}\n\n![{title}]({name})\n" for title, name in figures.items()]
    for group in GROUPS:
        if results.cases[group]:
            columns = CaseRecord.COLUMNS + (("specific_tension",) if group == "specific_tension" else ())
            out += [f"## Cases: {group}", "", _table(results.cases[group], columns), ""]
    out += ["## Frequency response of activation dynamics", "",
            "| c | A | -3 dB bandwidth (Hz) | attenuation at 6 Hz (dB) |", "|---|---|---|---|"]
    out += [f"| {p.c:g} | {p.A:g} | {_fmt(p.bandwidth_3db_hz)} | {_fmt(p.attenuation_6hz_db)} |"
            for p in results.frequency_response]
    out += ["", *parametrization_section(results), *steady_section(results), NOTES]
    path.write_text("\n".join(out) + "\n")
