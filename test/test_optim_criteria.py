"""Maximum-tapping-frequency criteria on synthetic sweeps."""

import dataclasses

import numpy as np
import pytest

from finger_tap.optim.criteria import (
    CRITERIA,
    KNEE_LEVEL,
    SATURATION,
    TRACKING_FRACTION,
    hinge_fit,
    j2_knee,
    j2_knee_estimate,
    max_tapping_frequency,
    saturated,
    tracking,
    unsaturated,
)
from finger_tap.optim.records import CaseRecord


def record(**fields) -> CaseRecord:
    """A case record with the given fields; the rest are neutral numbers."""
    values = {f.name: 0.0 for f in dataclasses.fields(CaseRecord) if f.default is dataclasses.MISSING}
    values.update(mass_scale=1.0, specific_tension=50.0, starts=1, flexor=(0.0,) * 15, extensor=(0.0,) * 15)
    values.update(fields)
    return CaseRecord(**values)


def sweep(max_u, rms_deg, j2):
    return [record(frequency=2.0 + 0.5 * i, max_u_flexor=0.1, max_u_extensor=u, rms_error_deg=e, amplitude=0.31,
                   J2=j) for i, (u, e, j) in enumerate(zip(max_u, rms_deg, j2, strict=True))]


def test_criteria_pick_the_last_passing_frequency():
    records = sweep([0.2, 0.5, 0.9, 1.0, 1.0, 1.0], [0.1, 0.5, 1.0, 2.5, 6.0, 9.0],
                    [1e-4, 3e-4, 6e-4, 1e-3, 3e-3, 1e-2])
    assert unsaturated(records) == 3.0
    assert tracking(records) == 3.0  # 10 % of 0.31 rad = 1.78 deg
    table = max_tapping_frequency(records, records[:2])
    assert set(table) == {"unsaturated_excitation", "tracking_error", "j2_knee"}
    assert all(v.definition for v in table.values())
    assert table["j2_knee"].value_small_amplitude is None  # two points: no knee
    assert table["unsaturated_excitation"].at_sweep_end_small_amplitude  # never saturated in 2-2.5 Hz
    assert not table["unsaturated_excitation"].at_sweep_end


def test_criteria_when_never_or_always_met():
    saturated = sweep([1.0, 1.0, 1.0], [5.0, 6.0, 7.0], np.geomspace(1e-2, 1e-1, 3))
    assert unsaturated(saturated) is None
    assert tracking(saturated) is None
    easy = sweep([0.1, 0.2, 0.3], [0.1, 0.1, 0.1], [1e-6, 1e-6, 1e-6])
    assert unsaturated(easy) == 3.0
    assert j2_knee(easy) is None  # flat: no knee


FREQUENCIES = np.arange(2.0, 7.51, 0.5)  # Hz, the paper's sweep


def hinge_sweep(f, knee, below, above, noise=0.0, rng=None):
    """A sweep whose log10 J2 rises by ``below`` per Hz up to ``knee`` (Hz) and ``above`` beyond,
    times lognormal noise of relative size ``noise``."""
    log_j2 = -4 + below * (f - 2) + (above - below) * np.maximum(0, f - knee)
    if noise:
        log_j2 = log_j2 + rng.normal(0, noise, len(f)) / np.log(10)
    return [record(frequency=float(x), amplitude=0.31, J2=float(10 ** y)) for x, y in zip(f, log_j2, strict=True)]


def knees(f, knee, below, above, draws=200, noise=0.05):
    """The knee estimates of ``draws`` noisy copies of a hinge sweep (None where none is reported)."""
    rng = np.random.default_rng(7)
    return [j2_knee_estimate(hinge_sweep(f, knee, below, above, noise, rng)) for _ in range(draws)]


def test_the_knee_is_the_break_of_a_two_line_fit():
    exact = j2_knee_estimate(hinge_sweep(FREQUENCIES, 6.0, 0.25, 0.75))
    assert exact.knee == 6.0 and exact.low == exact.high == 6.0  # no residual: a point interval
    assert exact.fit.slope == pytest.approx(0.25) and exact.fit.slope_change == pytest.approx(0.5)
    assert j2_knee(hinge_sweep(FREQUENCIES, 4.3, 0.5, 1.0)) == 4.3  # between sweep frequencies
    assert j2_knee(hinge_sweep(FREQUENCIES, 6.0, 0.75, 0.25)) is None  # slower growth beyond: no knee


def test_the_knee_holds_under_five_percent_noise_on_j2():
    found = knees(FREQUENCIES, 6.0, 0.25, 0.75)
    values = np.array([k.knee for k in found if k is not None])
    assert len(values) >= 0.95 * len(found)  # measured 100 %
    assert np.all(np.abs(values - 6.0) <= 0.5)  # measured: all
    covered = np.mean([k.low <= 6.0 <= k.high for k in found if k is not None])
    assert covered >= 0.85  # a 95 % interval; measured 94.5 %


def test_a_truncated_sweep_gives_the_knee_or_mostly_none():
    two_beyond = [k for k in knees(FREQUENCIES[FREQUENCIES <= 7.0], 6.0, 0.25, 0.75) if k is not None]
    assert len(two_beyond) >= 190 and all(abs(k.knee - 6.0) <= 0.5 for k in two_beyond)  # measured 200, within 0.18
    # one frequency beyond the knee: it is at the edge of the knees tried, so mostly none; measured 9 of 200,
    # all between 5.8 and 6 Hz
    one_beyond = [k for k in knees(FREQUENCIES[FREQUENCIES <= 6.5], 6.0, 0.25, 0.75) if k is not None]
    assert len(one_beyond) <= 15 and all(abs(k.knee - 6.0) <= 0.25 for k in one_beyond)
    # none beyond: the knee cannot be seen; measured 1 of 200 (a false knee at 3.5 Hz from the noise)
    assert sum(k is not None for k in knees(FREQUENCIES[FREQUENCIES <= 6.0], 6.0, 0.25, 0.75)) <= 10


def test_noise_and_a_dip_are_not_a_knee():
    line = knees(FREQUENCIES, 6.0, 0.4, 0.4)
    assert sum(k is not None for k in line) <= 10  # at most 5 % false knees; measured 2 %
    dip = hinge_sweep(FREQUENCIES, 6.0, 0.4, 0.4)
    dip[3] = dataclasses.replace(dip[3], J2=0.8 * dip[3].J2)  # 3.5 Hz: the end of the flattest segment
    assert j2_knee(dip) is None


def test_a_failure_ends_the_passing_run_even_where_later_frequencies_pass_again():
    records = sweep([0.2, 1.0, 0.3], [0.1, 5.0, 0.1], [1e-4, 2e-4, 3e-4])
    assert unsaturated(records) == 2.0 and tracking(records) == 2.0


def test_the_thresholds_are_pinned_at_their_boundary():
    """Saturated from SATURATION on; tracking passes up to exactly TRACKING_FRACTION of the amplitude."""
    assert saturated(SATURATION) and not saturated(np.nextafter(SATURATION, 0.0))
    bound = TRACKING_FRACTION * 0.31  # rad
    at = np.degrees(bound)
    while np.radians(at) > bound:  # the largest rms (deg) whose radians are within the bound
        at = np.nextafter(at, 0.0)
    while np.radians(np.nextafter(at, np.inf)) <= bound:
        at = np.nextafter(at, np.inf)
    assert tracking(sweep([0.1, 0.1], [0.1, at], [1e-4, 2e-4])) == 2.5
    assert tracking(sweep([0.1, 0.1], [0.1, np.nextafter(at, np.inf)], [1e-4, 2e-4])) == 2.0


def test_the_hinge_fits_standard_error_and_residual_variance_are_those_of_least_squares():
    """Independent fact (Monte Carlo): with Gaussian noise of sigma on log10 J2 and the knee held, rss / dof is
    unbiased for sigma^2 on n - 3 degrees of freedom, and slope_change_se^2 estimates the variance of
    slope_change over noise draws; a knee chosen from the data costs one more degree of freedom."""
    rng = np.random.default_rng(3)
    f, sigma = FREQUENCIES, 0.05
    truth = -4 + 0.25 * (f - 2) + 0.5 * np.maximum(0, f - 5.0)
    fits = [hinge_fit(f, truth + rng.normal(0, sigma, f.size), 5.0) for _ in range(4000)]
    assert {fit.dof for fit in fits} == {f.size - 3}
    assert np.mean([fit.rss / fit.dof for fit in fits]) == pytest.approx(sigma ** 2, rel=0.04)
    changes = np.array([fit.slope_change for fit in fits])
    assert changes.mean() == pytest.approx(0.5, abs=0.01)
    assert np.mean([fit.slope_change_se ** 2 for fit in fits]) == pytest.approx(changes.var(), rel=0.08)
    assert hinge_fit(f, truth, 5.0, knee_fitted=True).dof == f.size - 4


@pytest.mark.parametrize("knee", [2.51, 2.75, 6.99, 6.75])
def test_a_knee_just_inside_the_knees_tried_is_found(knee):
    """Knees are tried from the second sweep frequency to the last but one (2.5 to 7 Hz here); an exact hinge
    anywhere strictly inside that range is found, at its own frequency."""
    assert j2_knee(hinge_sweep(FREQUENCIES, knee, 0.25, 0.75)) == pytest.approx(knee, abs=1e-9)


@pytest.mark.parametrize("knee", [2.5, 7.0])
def test_a_knee_at_the_end_of_the_knees_tried_is_not_reported(knee):
    """At the second or the last but one sweep frequency the knee's interval reaches the end of the knees tried:
    the sweep cannot tell it from a knee beyond, so none is reported."""
    assert j2_knee(hinge_sweep(FREQUENCIES, knee, 0.25, 0.75)) is None


def test_a_straight_line_and_a_perfect_track_give_no_knee_and_no_error():
    assert j2_knee(hinge_sweep(FREQUENCIES, 6.0, 0.4, 0.4)) is None  # exact: no slope change, no residual
    perfect = hinge_sweep(FREQUENCIES, 6.0, 0.25, 0.75)
    perfect[0] = dataclasses.replace(perfect[0], J2=0.0)  # J2 = 0 exactly: log10 floored, not -inf
    assert j2_knee(perfect) in (None, *FREQUENCIES)


def test_five_frequencies_are_the_fewest_with_a_knee():
    five = hinge_sweep(np.array([2.0, 3.0, 4.0, 5.0, 6.0]), 4.0, 0.25, 0.75)
    assert j2_knee(five) == 4.0
    assert j2_knee(five[:4]) is None


def test_the_knee_definition_states_its_interval_level():
    definition = next(c.definition for c in CRITERIA if c.name == "j2_knee")
    assert f"at {KNEE_LEVEL:g})" in definition and " 95% interval " in definition


def test_the_knees_interval_covers_the_true_knee_at_its_stated_level():
    """The 95 % interval (profile residuals against F(1, n - 4)) covers the true knee in 95 % of noise draws:
    measured 95.25 % of 2000 (binomial sd 0.49 %); an F(2, n - 4) bound gives 93.1 %, a bound twice as loose
    99.45 %."""
    found = [k for k in knees(FREQUENCIES, 6.0, 0.25, 0.75, draws=2000) if k is not None]
    assert len(found) >= 1900
    covered = np.mean([k.low <= 6.0 <= k.high for k in found])
    assert 1 - KNEE_LEVEL - 0.012 <= covered <= 1 - KNEE_LEVEL + 0.012
