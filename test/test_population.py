"""The population layer without a cluster: the space file, the designs, the search, the analysis against SALib."""

from __future__ import annotations

import math

import numpy as np
import pytest
from SALib.sample import latin

from finger_tap.cli import main
from finger_tap.model import default_plant
from finger_tap.optim.criteria import SATURATION
from finger_tap.population import analysis
from finger_tap.population.sampling import design, subjects_of
from finger_tap.population.search import Probe, SearchSettings, locate
from finger_tap.population.space import load_space, space_from_mapping

GOOD = """\
parameters:
  specific_tension:
    unit: N/cm^2
    range: [15, 100]
    reference: 50
    scales: [flexor.max_isometric_force, extensor.max_isometric_force]
    source: paper
  moment_arm:
    range: [0.8, 1.2]
    scales: [flexor.moment_arm, extensor.moment_arm]
    source: ours
"""


def test_default_space_is_the_issues_eight_parameters_each_with_a_source():
    space = load_space(None, default_plant())
    assert space.names == ("specific_tension", "optimal_fiber_length", "tendon_slack_length", "moment_arm",
                           "activation_time_constant", "deactivation_time_constant", "max_contraction_velocity",
                           "finger_mass_and_inertia")
    assert all(p.source and p.low < p.reference < p.high for p in space.parameters)
    assert subjects_of("morris", 10, len(space.names)) == 90
    assert space.plant_for(default_plant(), space.reference_values()) == default_plant()


def test_a_subjects_plant_scales_by_value_over_reference_and_keeps_fibres_optimal_at_zero():
    space = space_from_mapping({"parameters": {
        "specific_tension": {"range": [15, 100], "reference": 50, "source": "s",
                             "scales": ["flexor.max_isometric_force", "extensor.max_isometric_force"]},
        "fibre": {"range": [0.8, 1.2], "source": "s", "scales": ["flexor.optimal_fiber_length"]}}}, "t")
    base = default_plant()
    plant = space.plant_for(base, {"specific_tension": 25.0, "fibre": 1.1})
    assert plant.flexor.max_isometric_force == pytest.approx(310.5 / 2)
    assert plant.extensor.max_isometric_force == pytest.approx(102.5 / 2)
    assert plant.flexor.optimal_fiber_length == pytest.approx(0.178 * 1.1)
    assert plant.flexor.musculotendon_length_at_zero == pytest.approx(0.178 * 1.1 + 0.15)
    assert plant.extensor.musculotendon_length_at_zero == pytest.approx(0.328)


BAD = {
    "range_order": (GOOD.replace("[15, 100]", "[100, 15]"), "parameters.specific_tension.range"),
    "range_shape": (GOOD.replace("[15, 100]", "[15]"), "parameters.specific_tension.range"),
    "range_nan": (GOOD.replace("[15, 100]", "[15, .nan]"), "parameters.specific_tension.range"),
    "missing_source": (GOOD.replace("    source: ours\n", ""), "parameters.moment_arm: missing 'source'"),
    "unknown_scale": (GOOD.replace("flexor.moment_arm,", "flexor.moment_arms,"), "parameters.moment_arm.scales"),
    "distribution": (GOOD.replace("    source: paper", "    distribution: gamma\n    source: paper"),
                     "parameters.specific_tension.distribution"),
    "triang_peak": (GOOD.replace("    source: paper", "    distribution: triang\n    source: paper"),
                    "missing 'peak'"),
    "unknown_key": (GOOD.replace("    source: paper", "    sauce: paper\n    source: paper"),
                    "parameters.specific_tension.sauce"),
    "twice_scaled": (GOOD.replace("[flexor.moment_arm, extensor.moment_arm]", "[flexor.max_isometric_force]"),
                     "parameters.moment_arm.scales"),
    "top_level": (GOOD + "musculotendon_path: bent\n", "musculotendon_path"),
    "refused_plant": (GOOD.replace("[0.8, 1.2]", "[0.8, 40]"), "parameters.moment_arm.range"),
    "yaml": ("parameters: [unclosed\n", "malformed YAML"),
    "empty": ("parameters: {}\n", "parameters must be a non-empty mapping"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_space_file_is_one_line_naming_the_key_and_status_2(case, tmp_path, capsys):
    text, key = BAD[case]
    space = tmp_path / "space.yaml"
    space.write_text(text)
    status = main(["population", "--space", str(space), "--out", str(tmp_path / "out"), "--quick"])
    err = capsys.readouterr().err
    assert status == 2
    assert len(err.strip().splitlines()) == 1 and key in err and "Traceback" not in err, err
    assert not (tmp_path / "out").exists()


def test_bad_design_arguments_are_status_2(tmp_path, capsys):
    space = tmp_path / "space.yaml"
    space.write_text(GOOD)
    for argv, key in ((["--method", "sobol", "--samples", "12"], "power of 2"), (["--samples", "1"], "--samples"),
                      (["--seed", "-1"], "--seed")):
        assert main(["population", "--space", str(space), "--out", str(tmp_path / "o"), *argv]) == 2
        assert key in capsys.readouterr().err


def test_same_seed_same_design_and_lhs_is_salibs_own():
    space = space_from_mapping(__import__("yaml").safe_load(GOOD), "t")
    a, b = design(space, "lhs", 5, seed=3), design(space, "lhs", 5, seed=3)
    assert a.digest() == b.digest() and design(space, "lhs", 5, seed=4).digest() != a.digest()
    assert np.array_equal(a.matrix, latin.sample(space.salib_problem(), 5, seed=3))
    assert design(space, "morris", 3, 0).subjects == 9 and design(space, "sobol", 4, 0).subjects == 16


def _threshold(crossing: float, slope: float = 0.45):
    """max u rising linearly with frequency, reaching SATURATION at ``crossing``, clamped at 1 above it."""
    calls = []

    def probe(f: float) -> Probe:
        calls.append(f)
        u = SATURATION + slope * (f - crossing)
        return Probe(f, 1.0 if u >= SATURATION else u)

    return probe, calls


@pytest.mark.parametrize("crossing", [6.337, 6.0001, 3.21, 9.87, 14.2])
def test_the_search_brackets_the_first_saturation_to_the_tolerance(crossing):
    probe, calls = _threshold(crossing)
    s = SearchSettings()
    limit = locate(probe, s)
    assert limit.censored is None
    assert limit.f_max < crossing <= limit.f_saturated
    assert limit.f_saturated - limit.f_max <= s.tolerance + 1e-12
    assert limit.f_max in calls and limit.f_saturated in calls and len(calls) == len(limit.probes)
    assert len(calls) <= 10


def test_a_bracket_one_step_wide_takes_three_bisections():
    probe, calls = _threshold(6.21)  # 6.0 unsaturated, 6.4 saturated: [6.0, 6.4] is one step
    locate(probe, SearchSettings())
    assert calls == [6.0, 6.4, 6.2, 6.3, 6.25]


def test_the_search_reports_censoring_at_both_ends():
    s = SearchSettings()
    above = locate(_threshold(40.0, slope=0.001)[0], s)
    assert above.censored == "above" and above.f_max == s.highest and above.f_saturated is None
    below = locate(_threshold(0.5)[0], s)
    assert below.censored == "below" and below.f_max is None and below.f_saturated == s.lowest


def _space(n: int, low: float = 0.0, high: float = 1.0):
    keys = ["finger.mass", "finger.com_distance", "finger.gravity", "muscle.active_shape"]
    return space_from_mapping({"parameters": {f"x{i}": {"range": [low, high], "reference": (low + high) / 2 or 1,
                                                        "source": "test", "scales": [keys[i]]} for i in range(n)}}, "t")


def test_morris_indices_of_a_linear_function_are_its_slopes_times_the_ranges():
    space = _space(3, 0.0, 2.0)
    d = design(space, "morris", 20, seed=1)
    slopes = np.array([3.0, -1.0, 0.0])
    result = analysis.sensitivity(space, d, d.matrix @ slopes)
    for name, a in zip(space.names, slopes, strict=True):
        assert result["indices"][name]["mu_star"] == pytest.approx(abs(a) * 2.0)
        assert result["indices"][name]["mu"] == pytest.approx(a * 2.0)
        assert result["indices"][name]["sigma"] == pytest.approx(0.0, abs=1e-9)


def test_sobol_indices_of_the_ishigami_function_match_its_closed_form():
    space = _space(3, -math.pi, math.pi)
    d = design(space, "sobol", 1024, seed=2)
    x = d.matrix
    y = np.sin(x[:, 0]) + 7 * np.sin(x[:, 1]) ** 2 + 0.1 * x[:, 2] ** 4 * np.sin(x[:, 0])
    # Ishigami and Homma 1990, a = 7, b = 0.1: S1 = (0.3139, 0.4424, 0), ST = (0.5576, 0.4424, 0.2437)
    result = analysis.sensitivity(space, d, y)["indices"]
    for name, s1, st in zip(space.names, (0.3139, 0.4424, 0.0), (0.5576, 0.4424, 0.2437), strict=True):
        assert abs(result[name]["S1"] - s1) <= max(2 * result[name]["S1_conf"], 0.03)
        assert abs(result[name]["ST"] - st) <= max(2 * result[name]["ST_conf"], 0.03)


def test_morris_leaves_out_a_trajectory_with_a_refused_subject_and_sobol_says_why():
    space = _space(2)
    d = design(space, "morris", 4, seed=0)
    y = d.matrix.sum(axis=1)
    y[4] = np.nan  # second trajectory (rows 3-5)
    assert analysis.sensitivity(space, d, y)["trajectories"] == 3
    s = design(space, "sobol", 8, seed=0)
    assert "without a result" in analysis.sensitivity(space, s, np.full(s.subjects, np.nan))["why"]


def test_rank_correlations_and_the_distribution():
    space = _space(2)
    x = latin.sample(space.salib_problem(), 50, seed=0)
    y = np.exp(x[:, 0]) - 0.1 * x[:, 1]
    rho = analysis.rank_correlations(space, x, y)
    assert rho["x0"]["rho"] > 0.95 and rho["x1"]["rho"] < 0.2
    d = analysis.distribution(np.array([6.0, 6.3, 6.5, 7.0, np.nan]))
    assert d["n"] == 4 and d["median"] == pytest.approx(6.4) and d["in_experimental_band"] == 0.5
    assert analysis.percentile_of(6.3, np.array([6.0, 6.3, 6.5, 7.0])) == pytest.approx(0.375)
