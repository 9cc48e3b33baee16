"""Excitation-to-activation frequency response: the paper's Fig. 5 numbers, from the model's own law."""

import numpy as np
import pytest

from finger_tap.model import default_plant
from finger_tap.optim.activation_response import response

FREQUENCIES = np.arange(0.5, 10.01, 0.25)


@pytest.fixture(scope="module")
def full_range():
    return response(default_plant(), 0.5, 0.5, FREQUENCIES)


def test_full_range_sine_has_the_papers_bandwidth_and_6hz_attenuation(full_range):
    # paper: -3 dB near 4.5 Hz, 4 dB (63 %) at 6 Hz; measured here 4.58 Hz and 4.01 dB
    assert full_range.bandwidth_3db_hz == pytest.approx(4.5, abs=0.25)
    assert full_range.attenuation_db(6.0) == pytest.approx(4.0, abs=0.25)
    assert 10 ** (-full_range.attenuation_db(6.0) / 20) == pytest.approx(0.63, abs=0.02)


def test_low_pass_shape(full_range):
    assert full_range.gain[0] == pytest.approx(1.0, abs=0.03)  # 0.5 Hz: a follows u
    assert np.all(np.diff(full_range.gain) < 0)
    assert np.all(full_range.phase_deg < 0) and full_range.phase_deg[-1] < full_range.phase_deg[0]


def test_response_depends_on_the_operating_point():
    """The law is nonlinear (tau grows with a on the way up, shrinks on the way down)."""
    low = response(default_plant(), 0.3, 0.2, FREQUENCIES)
    high = response(default_plant(), 0.7, 0.2, FREQUENCIES)
    assert high.bandwidth_3db_hz > low.bandwidth_3db_hz + 0.5


def test_slower_deactivation_narrows_the_bandwidth(full_range):
    slow = default_plant().replace(**{"muscle.deactivation_time_constant": 0.1})
    assert response(slow, 0.5, 0.5, FREQUENCIES).bandwidth_3db_hz < full_range.bandwidth_3db_hz - 1.0
