"""After the cases: frequency response, maximum-frequency criteria, figures and REPORT.md."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from finger_tap.model import Plant
from finger_tap.optim import figures, parametrization_report, steady_report
from finger_tap.optim.activation_response import OperatingPointResponse, response
from finger_tap.optim.criteria import max_tapping_frequency
from finger_tap.optim.force_surface import force_surface
from finger_tap.optim.records import ResponseSummary, StudyResults
from finger_tap.optim.report import write_report
from finger_tap.optim.task import Task

#: (c, A) operating points of the excitation-activation response; the paper's is (0.5, 0.5).
OPERATING_POINTS = ((0.5, 0.5), (0.5, 0.25), (0.3, 0.2), (0.7, 0.2))


def frequency_response(plant: Plant, quick: bool) -> list[OperatingPointResponse]:
    """The activation frequency response (0.5-10 Hz) at every operating point."""
    frequencies = np.arange(0.5, 10.0 + 1e-9, 0.5 if quick else 0.25)
    return [response(plant, c, A, frequencies) for c, A in OPERATING_POINTS]


def summary(r: OperatingPointResponse) -> ResponseSummary:
    """What study.json keeps of a response."""
    return ResponseSummary(r.c, r.A, tuple(r.frequencies.tolist()), tuple(r.gain.tolist()),
                           tuple(r.phase_deg.tolist()), r.bandwidth_3db_hz, r.attenuation_db(6.0))


def draw_figures(plant: Plant, task: Task, results: StudyResults, responses: list[OperatingPointResponse],
                 out: Path, client=None) -> dict[str, str]:
    """Every figure of the report, written to ``out``; {title: file name}. With ``client`` (a ``distributed.Client``)
    the figures that re-simulate cases (Fig. 2 per sweep frequency, the mass figure: two thirds of the drawing
    time) are drawn on its workers, each returning its PNG, while this process draws the others."""
    names: dict[str, str] = {}
    sweep = results.cases["sweep"]
    case_figures: dict[str, tuple] = {}  # file name: (draw, its arguments but the file)
    for r in sweep:
        name = f"fig2_{r.frequency:g}Hz.png"
        case_figures[name] = (figures.figure_case, plant, task, r)
        names[f"Fig. 2: {r.frequency:g} Hz"] = name
    full, half = results.at("sweep", 2.0), results.at("mass_50", 2.0)
    if full and half:
        case_figures["mass_sensitivity.png"] = (figures.figure_mass, plant, task, full, half)
    pngs = {}
    for name, (draw, *arguments) in case_figures.items():
        if client is None:
            draw(*arguments, out / name)
        else:
            pngs[name] = client.submit(figures.png, draw, *arguments, pure=False)
    figures.figure_costs(sweep, results.cases["small_amplitude"], out / "fig4_costs.png")
    names["Fig. 4: costs and tracking share against frequency"] = "fig4_costs.png"
    figures.figure_frequency_response(responses, out / "fig5_frequency_response.png")
    names["Fig. 5: excitation-to-activation frequency response"] = "fig5_frequency_response.png"
    r6 = results.at("sweep", 6.0)
    fastest = -r6.max_fiber_speed / (plant.flexor.optimal_fiber_length * plant.muscle.max_contraction_velocity) \
        if r6 else None
    figures.figure_force_surface(force_surface(plant), out / "fig6_force_length_velocity.png", fastest)
    names["Fig. 6: force-length-velocity surface (red: fastest shortening at 6 Hz)"] = \
        "fig6_force_length_velocity.png"
    if full and half:
        names["Mass sensitivity at 2 Hz"] = "mass_sensitivity.png"
    names.update(parametrization_report.draw(results, out))
    names.update(steady_report.draw(results, out))
    for name, future in pngs.items():
        (out / name).write_bytes(future.result())
    return names


def finish(plant: Plant, task: Task, results: StudyResults, out: Path, say: Callable[[str], None],
           client=None, responses: list[OperatingPointResponse] | None = None) -> StudyResults:
    """Add the response (``responses``, :func:`frequency_response`'s, computed here if None) and criteria to the
    results, write study.json, figures (some on ``client``'s workers, if given: :func:`draw_figures`) and
    REPORT.md."""
    say("frequency response of activation dynamics")
    if responses is None:
        responses = frequency_response(plant, bool(results.plan.get("quick")))
    results.frequency_response = [summary(r) for r in responses]
    results.max_tapping_frequency = max_tapping_frequency(results.cases["sweep"], results.cases["small_amplitude"])
    results.write(out / "study.json")
    say("figures")
    names = draw_figures(plant, task, results, responses, out, client)
    write_report(results, plant, names, out / "REPORT.md")
    say(f"report -> {out / 'REPORT.md'}")
    return results
