"""The claim table's verdicts, each computed by its stated rule: a study built to agree, and one built to differ."""

import dataclasses
import re

import numpy as np
import pytest
from test_optim_criteria import record

from finger_tap.model import default_plant
from finger_tap.optim import report
from finger_tap.optim.criteria import max_tapping_frequency
from finger_tap.optim.records import CaseRecord, ResponseSummary, StudyResults
from finger_tap.optim.report import AGREES, DIFFERS, UNDETERMINED, higher_limit

PLANT = default_plant()
MAIN = np.arange(2.0, 7.51, 0.5)  # Hz, the paper's sweep
SMALL = np.arange(2.0, 10.01, 0.5)  # Hz


def hinge_j2(f, knee, below, above):
    """J2 whose log10 rises by ``below`` per Hz up to ``knee`` (Hz), ``above`` beyond, with +/- 1 % ripple."""
    wobble = 0.01 * (-1.0) ** np.arange(len(f))
    return 10 ** (-4 + below * (f - 2) + (above - below) * np.maximum(0, f - knee) + wobble)


def rows(frequencies, saturates_from, j2, amplitude=0.31, **fields):
    """Sweep records: max u_ext rises to 1 at ``saturates_from`` Hz, the flexor stays low."""
    return [record(frequency=float(f), amplitude=amplitude, J2=float(j), rms_error_deg=0.05 * f,
                   max_u_flexor=0.3, max_u_extensor=1.0 if f >= saturates_from else 0.5 + 0.05 * f,
                   mean_a_extensor=0.1, mean_a_flexor=0.02, max_fiber_speed=0.1, **fields)
            for f, j in zip(frequencies, j2, strict=True)]


def tension_rows(j2_by_tension, saturated_by_tension=None):
    saturated_by_tension = saturated_by_tension or {}
    return [record(frequency=f, amplitude=0.31, specific_tension=s, J2=j, rms_error_deg=1.0,
                   max_u_extensor=1.0 if saturated_by_tension.get(s) else 0.9)
            for f in (6.0, 7.0) for s, j in j2_by_tension.items()]


def study(sweep=None, small=None, mass_50=None, tension=None, response=(4.5, 4.0)):
    """A study whose numbers agree with every claim of the paper unless told otherwise."""
    results = StudyResults({"frequencies": list(MAIN), "quick": False, "seed": 0})
    sweep = rows(MAIN, 6.5, hinge_j2(MAIN, 6.5, 0.25, 0.75)) if sweep is None else sweep
    small = rows(SMALL, 9.0, hinge_j2(SMALL, 9.0, 0.2, 0.6), amplitude=0.0775) if small is None else small
    mass_50 = [dataclasses.replace(sweep[0], mass_scale=0.5, max_u_extensor=0.5 * sweep[0].max_u_extensor)
               ] if mass_50 is None else mass_50
    tension = tension_rows({35.0: 2e-2, 50.0: 1.5e-2, 70.0: 1e-2}) if tension is None else tension
    for group, records in (("sweep", sweep), ("small_amplitude", small), ("mass_50", mass_50),
                           ("specific_tension", tension)):
        for r in records:
            results.add(group, r)
    results.frequency_response = [ResponseSummary(0.5, 0.2, (1.0,), (1.0,), (0.0,), 6.0, 2.0),  # c as the paper's
                                  ResponseSummary(0.5, 0.5, (1.0,), (1.0,), (0.0,), *response),
                                  ResponseSummary(0.3, 0.5, (1.0,), (1.0,), (0.0,), 6.0, 2.0)]  # A as the paper's
    results.max_tapping_frequency = max_tapping_frequency(results.cases["sweep"], results.cases["small_amplitude"])
    return results


def verdict(claim, results):
    return claim(results, PLANT).verdict


def test_a_study_built_to_agree_agrees_with_every_claim():
    results = study()
    table = report.claims(results, PLANT)
    assert len(table) == len(report.CLAIMS)
    assert {c.claim: c.verdict for c in table} == {c.claim: AGREES for c in table}
    assert all(c.rule for c in table)


@pytest.mark.parametrize(("claim", "changes"), [
    (report.claim_maximum_frequency, {"sweep": rows(MAIN, 5.0, hinge_j2(MAIN, 5.0, 0.25, 0.75))}),
    (report.claim_maximum_frequency, {"sweep": rows(MAIN, 7.5, hinge_j2(MAIN, 7.5, 0.25, 0.75))}),
    (report.claim_extensor_saturates, {"sweep": rows(MAIN, 5.0, hinge_j2(MAIN, 5.0, 0.25, 0.75))}),
    (report.claim_extensor_saturates, {"sweep": rows(MAIN, 7.5, hinge_j2(MAIN, 7.5, 0.25, 0.75))}),
    (report.claim_tracking_knee, {"sweep": rows(MAIN, 6.5, hinge_j2(MAIN, 6.5, 0.4, 0.4))}),  # a straight line
    (report.claim_tracking_knee, {"sweep": rows(MAIN, 6.5, hinge_j2(MAIN, 6.5, 0.5, 0.2))}),  # slower beyond
    (report.claim_two_hertz, {"sweep": [dataclasses.replace(r, mean_a_flexor=0.06) for r in study().cases["sweep"]]}),
    (report.claim_half_mass, {"mass_50": [dataclasses.replace(study().cases["sweep"][0], mass_scale=0.5)]}),
    (report.claim_activation_response, {"response": (3.0, 4.0)}),
    (report.claim_activation_response, {"response": (4.5, 6.0)}),
    (report.claim_fiber_speed, {"sweep": [dataclasses.replace(r, max_fiber_speed=0.2)
                                          for r in study().cases["sweep"]]}),
    # the small amplitude saturating from 3 Hz (its limit 2.5 Hz, below the full amplitude's 6 Hz)
    (report.claim_small_amplitude, {"small": rows(SMALL, 3.0, hinge_j2(SMALL, 3.0, 0.2, 0.6), amplitude=0.0775)}),
    # J2 rising with the tension and no saturation flip
    (report.claim_specific_tension, {"tension": tension_rows({35.0: 1e-2, 50.0: 1.5e-2, 70.0: 2e-2})}),
    # J2 falling by only 5 %
    (report.claim_specific_tension, {"tension": tension_rows({35.0: 1e-2, 50.0: 0.98e-2, 70.0: 0.95e-2})}),
])
def test_a_study_built_to_differ_differs(claim, changes):
    assert verdict(claim, study()) == AGREES
    assert verdict(claim, study(**changes)) == DIFFERS


def test_the_tension_claim_agrees_when_a_higher_tension_ends_saturation():
    flat = {35.0: 1e-2, 50.0: 1e-2, 70.0: 1e-2}
    assert verdict(report.claim_specific_tension, study(tension=tension_rows(flat))) == DIFFERS
    assert verdict(report.claim_specific_tension, study(tension=tension_rows(flat, {35.0: True}))) == AGREES
    # saturation appearing at the higher tension is the wrong way round
    assert verdict(report.claim_specific_tension, study(tension=tension_rows(flat, {70.0: True}))) == DIFFERS


def test_a_limit_at_the_sweeps_end_is_only_a_lower_bound():
    assert higher_limit(6.0, False, 8.5, False) == AGREES
    assert higher_limit(6.0, False, 10.0, True) == AGREES  # at least 10 Hz, above 6
    assert higher_limit(6.0, False, 5.0, False) == DIFFERS
    assert higher_limit(6.0, False, 6.0, False) == DIFFERS
    assert higher_limit(6.0, False, 5.0, True) == UNDETERMINED  # the small sweep stopped at 5 Hz
    assert higher_limit(7.5, True, 8.0, False) == UNDETERMINED  # the main limit is at least 7.5 Hz
    assert higher_limit(6.0, False, None, False) == DIFFERS  # fails from the small sweep's first frequency
    assert higher_limit(None, False, 3.0, False) == AGREES
    assert higher_limit(None, False, None, False) == UNDETERMINED
    # a small sweep ending at 10 Hz unsaturated, against a main sweep unsaturated to its end: undecided
    never = rows(MAIN, 99.0, hinge_j2(MAIN, 6.5, 0.25, 0.75))
    assert verdict(report.claim_small_amplitude, study(sweep=never)) == UNDETERMINED
    assert verdict(report.claim_maximum_frequency, study(sweep=never)) == UNDETERMINED


def test_a_criterion_at_the_sweeps_end_is_shown_as_a_lower_bound():
    measured = report.claim_maximum_frequency(study(), PLANT).finding
    assert "unsaturated_excitation: 6 Hz" in measured and ">= 6" not in measured
    assert "tracking_error: >= 7.5 Hz" in measured  # 0.375 deg at 7.5 Hz, within 10 % of 0.31 rad
    never = rows(MAIN, 99.0, hinge_j2(MAIN, 6.5, 0.25, 0.75))
    assert "unsaturated_excitation: >= 7.5 Hz" in report.claim_maximum_frequency(study(sweep=never), PLANT).finding
    small = report.claim_small_amplitude(study(), PLANT).finding  # saturates from 9 Hz, 0.45 deg > 10 % of A there
    assert "unsaturated_excitation: 8.5 Hz" in small and "tracking_error: 8.5 Hz" in small


def test_the_knee_claim_needs_frequencies_on_both_sides_of_saturation():
    late = rows(MAIN, 7.5, hinge_j2(MAIN, 7.5, 0.25, 0.75))
    assert verdict(report.claim_tracking_knee, study(sweep=late)) == UNDETERMINED
    finding = report.claim_tracking_knee(study(), PLANT).finding  # built with slopes 0.25 and 0.75 per Hz
    below, above, knee = (float(x) for x in re.search(
        r"J2 ([\d.]+) per Hz below 6.5 Hz, ([\d.]+) above.*knee of log10 J2 at ([\d.]+) Hz", finding).groups())
    assert below == pytest.approx(0.25, abs=0.01) and above == pytest.approx(0.75, abs=0.01)
    assert knee == pytest.approx(6.5, abs=0.1)


def _at(value: float, inside: bool, upward: bool) -> float:
    """``value`` itself (a closed end, inside) or the next float beyond it (outside; upward: above)."""
    return value if inside else float(np.nextafter(value, np.inf if upward else -np.inf))


@pytest.mark.parametrize(("end", "upward"), [(0.35, False), (0.7, True)])
@pytest.mark.parametrize("inside", [True, False])
def test_the_half_mass_claim_is_pinned_at_its_ends(end, upward, inside):
    """max u_ext at half mass 0.35-0.7 of the full mass's: its ends agree, the next floats beyond them differ."""
    full = study().cases["sweep"][0]
    ratio = _at(end, inside, upward)
    half = dataclasses.replace(full, mass_scale=0.5, max_u_extensor=ratio * full.max_u_extensor)
    assert half.max_u_extensor / full.max_u_extensor == ratio  # the claim's own division gives the ratio back
    assert verdict(report.claim_half_mass, study(mass_50=[half])) == (AGREES if inside else DIFFERS)


@pytest.mark.parametrize(("end", "upward"), [(0.08, False), (0.16, True)])
@pytest.mark.parametrize("inside", [True, False])
def test_the_fibre_speed_claim_is_pinned_at_its_ends(end, upward, inside):
    sweep = [dataclasses.replace(r, max_fiber_speed=_at(end, inside, upward)) for r in study().cases["sweep"]]
    assert verdict(report.claim_fiber_speed, study(sweep=sweep)) == (AGREES if inside else DIFFERS)


def test_the_two_hertz_claim_needs_more_than_twice_the_flexors_activation():
    def at(ratio):
        return [dataclasses.replace(r, mean_a_extensor=ratio * r.mean_a_flexor) for r in study().cases["sweep"]]
    assert verdict(report.claim_two_hertz, study(sweep=at(2.0))) == DIFFERS
    assert verdict(report.claim_two_hertz, study(sweep=at(float(np.nextafter(2.0, 3.0))))) == AGREES


@pytest.mark.parametrize(("bandwidth", "attenuation", "expected"), [
    (4.0 + 1e-9, 4.0, AGREES), (5.0 - 1e-9, 4.0, AGREES), (4.0, 4.0, DIFFERS), (5.0, 4.0, DIFFERS),
    (4.5, 3.5 + 1e-9, AGREES), (4.5, 4.5 - 1e-9, AGREES), (4.5, 3.5, DIFFERS), (4.5, 4.5, DIFFERS),
])
def test_the_activation_claim_is_pinned_at_its_tolerances(bandwidth, attenuation, expected):
    """Bandwidth within (strictly) 0.5 Hz of 4.5 Hz and attenuation within 0.5 dB of 4 dB."""
    assert verdict(report.claim_activation_response, study(response=(bandwidth, attenuation))) == expected


@pytest.mark.parametrize(("saturates_from", "expected"), [(5.5, DIFFERS), (6.0, AGREES), (7.0, AGREES),
                                                          (7.5, DIFFERS)])
def test_the_frequency_claims_are_pinned_at_their_ends(saturates_from, expected):
    """Saturation first at 6 or 7 Hz agrees (the extensor claim's 6-7 Hz, both ends in), at 5.5 or 7.5 Hz not;
    the last unsaturated frequency (one step below) must lie in 5.5-6.5 Hz, both ends in."""
    sweep = rows(MAIN, saturates_from, hinge_j2(MAIN, saturates_from, 0.25, 0.75))
    assert verdict(report.claim_extensor_saturates, study(sweep=sweep)) == expected
    assert verdict(report.claim_maximum_frequency, study(sweep=sweep)) == expected


@pytest.mark.parametrize(("fall", "expected"), [(report.TENSION_J2_FALL, AGREES),
                                                (float(np.nextafter(report.TENSION_J2_FALL, 1.0)), DIFFERS)])
def test_the_tension_claim_is_pinned_at_its_fall(fall, expected):
    tension = tension_rows({35.0: 1.0, 50.0: 1.0, 70.0: fall})  # J2 at the highest tension: ``fall`` of the lowest's
    assert verdict(report.claim_specific_tension, study(tension=tension)) == expected


def test_every_finding_reports_the_numbers_of_its_study():
    """The findings' numbers, recomputed here from what the study was built with (not read back from the claims)."""
    results = study()
    found = {c.claim: c.finding for c in report.claims(results, PLANT)}
    sweep = results.cases["sweep"]
    two, half = sweep[0], results.cases["mass_50"][0]
    assert found["2 Hz: extensor does most of the work, flexor nearly silent"] == (
        f"rms error {two.rms_error_deg:.3f} deg; mean a_ext {two.mean_a_extensor:.4f} vs a_flex "
        f"{two.mean_a_flexor:.4f} (x{two.mean_a_extensor / two.mean_a_flexor:.1f}); max u_flex {two.max_u_flexor:.3f}")
    assert found["50 % mass and inertia at 2 Hz"] == (
        f"rms error {half.rms_error_deg:.3f} vs {two.rms_error_deg:.3f} deg; max u_ext {half.max_u_extensor:.3f} vs "
        f"{two.max_u_extensor:.3f} (x0.50); mean a_ext x1.00")
    assert found["Activation dynamics: low-pass, -3 dB near 4.5 Hz, 4 dB (63 %) at 6 Hz"] == (
        "c = 0.5, A = 0.5: 4.50 Hz, 4.00 dB (63%); other operating points: c=0.5 A=0.2: 6 Hz; c=0.3 A=0.5: 6 Hz")
    speed = 0.1  # m/s, as rows() builds every record
    assert found["Fibre shortening speed at about 6 Hz"] == (
        f"max fibre speed 100 mm/s ({speed / PLANT.flexor.optimal_fiber_length:.2f} L_opt/s)")
    top = results.cases["small_amplitude"][-1]
    assert found["Small amplitude (25 %) reaches higher frequencies, activation dynamics the bottleneck"].endswith(
        f"; at 10 Hz: rms {top.rms_error_deg:.2f} deg, max u flex 0.30, ext 1.00, mean a flex 0.020, ext 0.100")
    assert found["Result depends on specific tension"].startswith(
        "6 Hz, 35 N/cm^2: J2 0.02, rms 1.00 deg, max u_ext 0.90; 6 Hz, 50 N/cm^2: J2 0.015, rms 1.00 deg")
    # the two lines meeting at the first saturated frequency (6.5 Hz), by least squares on their own basis
    f = np.array([r.frequency for r in sweep])
    y = np.log10([r.J2 for r in sweep])
    (_, below, change), *_ = np.linalg.lstsq(np.column_stack([np.ones_like(f), f - 6.5, np.maximum(0, f - 6.5)]), y,
                                             rcond=None)
    assert found["Tracking worsens faster beyond saturation"].startswith(
        f"slope of log10 J2 {below:.3f} per Hz below 6.5 Hz, {below + change:.3f} above (change {change:.3f} +/- ")
    assert found["Maximum tapping frequency"] == ("unsaturated_excitation: 6 Hz, tracking_error: >= 7.5 Hz, "
                                                  "j2_knee: 6.5 Hz")
    assert found["Extensor saturates (u_ext = 1)"] == "first sweep frequency with saturated max u_ext: 6.5 Hz"


@pytest.mark.parametrize(("saturates_from", "expected"), [(2.5, UNDETERMINED), (3.0, AGREES), (6.5, AGREES),
                                                          (7.0, UNDETERMINED)])
def test_the_knee_claim_is_decided_from_two_frequencies_on_each_side(saturates_from, expected):
    """Saturation at 3 Hz leaves 2 and 2.5 Hz below, at 6.5 Hz 7 and 7.5 Hz above: enough; one fewer is not."""
    sweep = rows(MAIN, saturates_from, hinge_j2(MAIN, saturates_from, 0.25, 0.75))
    assert verdict(report.claim_tracking_knee, study(sweep=sweep)) == expected


def test_the_tension_claim_pairs_the_lowest_and_highest_tension_of_each_frequency():
    """J2 halves from the lowest to the highest tension within each of 5, 6 and 7 Hz; paired across frequencies
    (one frequency's lowest tension with another's highest) it rises. 8 Hz has one tension: no pair."""
    j2 = {5.0: {35.0: 0.1, 50.0: 0.05}, 6.0: {50.0: 1.0, 70.0: 0.5}, 7.0: {35.0: 0.2, 70.0: 0.1}, 8.0: {35.0: 1.0}}
    tension = [record(frequency=f, amplitude=0.31, specific_tension=s, J2=j, rms_error_deg=1.0, max_u_extensor=0.9)
               for f, by_tension in j2.items() for s, j in by_tension.items()]
    assert verdict(report.claim_specific_tension, study(tension=tension)) == AGREES
    assert verdict(report.claim_specific_tension, study(tension=tension[-1:])) == UNDETERMINED


def _without(frequency):
    return [r for r in study().cases["sweep"] if r.frequency != frequency]


@pytest.mark.parametrize(("claim", "changes", "rows_left_out"), [
    (report.claim_two_hertz, {"sweep": _without(2.0), "mass_50": study().cases["mass_50"]}, 2),  # half mass too
    (report.claim_half_mass, {"mass_50": []}, 1),
    (report.claim_half_mass, {"mass_50": [dataclasses.replace(study().cases["mass_50"][0], frequency=4.0)]}, 1),
    (report.claim_fiber_speed, {"sweep": _without(6.0)}, 1),
    (report.claim_small_amplitude, {"small": []}, 1),
    (report.claim_specific_tension, {"tension": []}, 1),
])
def test_a_claim_without_its_cases_is_left_out_of_the_table(claim, changes, rows_left_out):
    results = study(**changes)
    assert claim(results, PLANT) is None
    assert len(report.claims(results, PLANT)) == len(report.CLAIMS) - rows_left_out


def test_the_half_mass_claim_compares_the_2_hz_cases():
    """A half-mass case at another frequency listed first is not the one compared with the full mass at 2 Hz."""
    half = study().cases["mass_50"][0]
    other = dataclasses.replace(half, frequency=4.0, max_u_extensor=0.99)
    assert verdict(report.claim_half_mass, study(mass_50=[other, half])) == AGREES


def test_the_activation_claim_without_the_papers_operating_point_is_left_out():
    results = study()
    results.frequency_response = [p for p in results.frequency_response if (p.c, p.A) != (0.5, 0.5)]
    assert report.claim_activation_response(results, PLANT) is None
    results = study(response=(None, None))  # its -3 dB point beyond the frequencies tried
    assert report.claim_activation_response(results, PLANT) is None


def test_the_activation_claim_reads_the_papers_operating_point_wherever_it_is_listed():
    """Neighbours on either side of c = 0.5, A = 0.5 listed first, each with a response that would differ."""
    results = study()
    paper = next(p for p in results.frequency_response if (p.c, p.A) == (0.5, 0.5))
    neighbours = [ResponseSummary(c, a, (1.0,), (1.0,), (0.0,), 2.0, 9.0)
                  for c, a in ((0.3, 0.5), (0.7, 0.5), (0.5, 0.2), (0.5, 0.8))]
    results.frequency_response = [*neighbours, paper]
    assert verdict(report.claim_activation_response, results) == AGREES


def test_a_silent_flexor_at_2_hz_agrees():
    """Mean flexor activation 0 (below any a_min, as an edited study.json may hold): the extensor does the work."""
    sweep = [dataclasses.replace(r, mean_a_flexor=0.0) for r in study().cases["sweep"]]
    assert verdict(report.claim_two_hertz, study(sweep=sweep)) == AGREES


@pytest.mark.parametrize(("speed", "mm_s"), [(0.1004, "100"), (0.1006, "101")])
def test_the_fibre_speed_finding_is_the_6_hz_case_in_mm_per_s(speed, mm_s):
    """0.1004 m/s rounds to 100 mm/s and 0.1006 m/s to 101; the other frequencies' 0.5 m/s would differ."""
    sweep = [dataclasses.replace(r, max_fiber_speed=speed if r.frequency == 6.0 else 0.5)
             for r in study().cases["sweep"]]
    claim = report.claim_fiber_speed(study(sweep=sweep), PLANT)
    assert claim.finding.startswith(f"max fibre speed {mm_s} mm/s ") and claim.verdict == AGREES


def _sections(text: str) -> dict[str, list[list[str]]]:
    """A markdown text's '## ' headings -> the rows of the tables under each, split into cells (separators out)."""
    found: dict[str, list[list[str]]] = {}
    rows_of: list[list[str]] = []
    for line in text.splitlines():
        if line.startswith("## "):
            rows_of = found.setdefault(line[3:], [])
        elif line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            rows_of.append(cells if any(set(c) - {"-"} for c in cells) else ["---"] * len(cells))
    return found


def test_the_report_file_lays_out_the_study(tmp_path):
    """REPORT.md read back as markdown: the plan, one table per group with cases, each cell its record's value."""
    results = study(mass_50=[])
    path = tmp_path / "REPORT.md"
    report.write_report(results, PLANT, {"Fig. 1: tracking": "fig1.png"}, path)
    text = path.read_text()
    assert "\nPlan: sweep 2-7.5 Hz (12 frequencies), quick = False, seed 0.\n" in text
    assert "![Fig. 1: tracking](fig1.png)" in text
    found = _sections(text)
    assert found["Claims of the paper against finger_tap"][2:] == [
        [c.claim, c.paper, c.finding, c.rule, c.verdict] for c in report.claims(results, PLANT)]
    limits = {row[0]: row[2:] for row in found["Maximum tapping frequency"][2:]}
    assert limits["unsaturated_excitation"] == ["6", "8.5"] and limits["tracking_error"] == [">= 7.5", "8.5"]
    assert [g for g in found if g.startswith("Cases: ")] == ["Cases: sweep", "Cases: small_amplitude",
                                                             "Cases: specific_tension"]
    for group in ("sweep", "small_amplitude", "specific_tension"):
        header, separator, *cells = found[f"Cases: {group}"]
        columns = list(CaseRecord.COLUMNS) + (["specific_tension"] if group == "specific_tension" else [])
        assert header == columns and separator == ["---"] * len(columns)
        assert len(cells) == len(results.cases[group])
        for r, row in zip(results.cases[group], cells, strict=True):
            assert [float(c) for c in row] == [pytest.approx(getattr(r, c), rel=5e-4, abs=1e-12) for c in columns]
    assert found["Frequency response of activation dynamics"][2:] == [
        ["0.5", "0.2", "6", "2"], ["0.5", "0.5", "4.5", "4"], ["0.3", "0.5", "6", "2"]]
