"""After the cases: frequency response, maximum-frequency criteria, figures and REPORT.md."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from finger_tap.model import Parameters
from finger_tap.optim import figures
from finger_tap.optim.activation_response import response
from finger_tap.optim.criteria import max_tapping_frequency
from finger_tap.optim.force_surface import force_surface
from finger_tap.optim.report import write_report
from finger_tap.optim.study import write_json

#: (c, A) operating points of the excitation-activation response; the paper's is (0.5, 0.5).
OPERATING_POINTS = ((0.5, 0.5), (0.5, 0.25), (0.3, 0.2), (0.7, 0.2))


def frequency_response(base: Parameters, quick: bool) -> tuple[dict[str, Any], list]:
    """study.json's ``frequency_response`` and the responses themselves (0.5-10 Hz)."""
    frequencies = np.arange(0.5, 10.0 + 1e-9, 0.5 if quick else 0.25)
    responses = [response(base, c, A, frequencies) for c, A in OPERATING_POINTS]
    return {"operating_points": [{
        "c": r.c, "A": r.A, "frequencies": r.frequencies.tolist(), "gain": r.gain.tolist(),
        "phase_deg": r.phase_deg.tolist(), "bandwidth_3db_hz": r.bandwidth_3db_hz,
        "attenuation_6hz_db": r.attenuation_db(6.0),
    } for r in responses]}, responses


def finish(base: Parameters, document: dict[str, Any], out: Path, say: Callable[[str], None]) -> dict[str, Any]:
    """Add the response and criteria to the document, write study.json, figures and REPORT.md."""
    say("frequency response of activation dynamics")
    document["frequency_response"], responses = frequency_response(base, document["plan"]["quick"])
    document["max_tapping_frequency"] = max_tapping_frequency(document["sweep"], document["small_amplitude"])
    write_json(out / "study.json", document)
    say("figures")
    names: dict[str, str] = {}
    for r in document["sweep"]:
        name = f"fig2_{r['frequency']:g}Hz.png"
        figures.figure_case(base, r, out / name)
        names[f"Fig. 2: {r['frequency']:g} Hz"] = name
    figures.figure_costs(document["sweep"], document["small_amplitude"], out / "fig4_costs.png")
    names["Fig. 4: costs and tracking share against frequency"] = "fig4_costs.png"
    figures.figure_frequency_response(responses, out / "fig5_frequency_response.png")
    names["Fig. 5: excitation-to-activation frequency response"] = "fig5_frequency_response.png"
    r6 = next((r for r in document["sweep"] if math.isclose(r["frequency"], 6.0)), None)
    fastest = -r6["max_fiber_speed"] / (base.flexor.optimal_fiber_length * base.muscle.max_contraction_velocity) \
        if r6 else None
    figures.figure_force_surface(force_surface(base), out / "fig6_force_length_velocity.png", fastest)
    names["Fig. 6: force-length-velocity surface (red: fastest shortening at 6 Hz)"] = \
        "fig6_force_length_velocity.png"
    full = next((r for r in document["sweep"] if math.isclose(r["frequency"], 2.0)), None)
    if full and document["mass_50"]:
        figures.figure_mass(base, full, document["mass_50"][0], out / "mass_sensitivity.png")
        names["Mass sensitivity at 2 Hz"] = "mass_sensitivity.png"
    write_report(document, names, out / "REPORT.md")
    say(f"report -> {out / 'REPORT.md'}")
    return document
