"""Maximum-tapping-frequency criteria on synthetic sweeps."""

import dataclasses

import numpy as np

from finger_tap.optim.criteria import j2_knee, max_tapping_frequency, tracking, unsaturated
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


def test_criteria_pick_the_last_passing_frequency_and_the_knee():
    records = sweep([0.2, 0.5, 0.9, 1.0, 1.0, 1.0], [0.1, 0.5, 1.0, 2.5, 6.0, 9.0],
                    [1e-4, 3e-4, 6e-4, 1e-3, 3e-3, 1e-2])
    assert unsaturated(records) == 3.0
    assert tracking(records) == 3.0  # 10 % of 0.31 rad = 1.78 deg
    assert j2_knee(records) == 3.5  # log J2 slopes 0.95, 0.6, 0.44, then 0.95: growth speeds up from 3.5 Hz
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
