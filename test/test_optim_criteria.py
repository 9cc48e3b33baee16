"""Maximum-tapping-frequency criteria on synthetic sweeps."""

import dataclasses

import numpy as np
import pytest

from finger_tap.optim.criteria import j2_knee, j2_knee_estimate, max_tapping_frequency, tracking, unsaturated
from finger_tap.optim.records import CaseRecord


def record(**fields) -> CaseRecord:
    """A case record with the given fields; the rest are neutral numbers."""
    values = {f.name: 0.0 for f in dataclasses.fields(CaseRecord)}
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
