"""Cross-check of the muscle against OpenSim 4.6's own Thelen2003Muscle (the field's reference).

One muscle spans a prescribed slider, so its path length l_mt(t) is known; both
implementations integrate activation and fibre length under the same excitation, from
the same initial fibre length, and must agree to integration accuracy.
"""

import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from finger_tap.model import default_plant
from finger_tap.model import layout as L
from finger_tap.model.muscle import activation_rate, contraction, static_fiber_length

if importlib.util.find_spec("opensim") is None:
    pytest.skip("opensim is not installed", allow_module_level=True)

P = default_plant()
REFERENCE = Path(__file__).parent / "fixtures" / "opensim_reference.py"


def _opensim(base: int, kind: str, path, excitation, a0: float) -> dict:
    """OpenSim's answer, computed in a child process (Moco's libcasadi and the casadi wheel clash)."""
    m_params = P.flexor if base == L.FLEXOR else P.extensor
    s = P.muscle
    request = {
        "kind": kind, "path": list(path), "excitation": list(excitation), "a0": a0,
        "f_max": m_params.max_isometric_force, "l_opt": m_params.optimal_fiber_length,
        "l_slack": m_params.tendon_slack_length,
        "muscle": {
            "activation_time_constant": s.activation_time_constant,
            "deactivation_time_constant": s.deactivation_time_constant,
            "minimum_activation": s.minimum_activation,
            "max_contraction_velocity": s.max_contraction_velocity,
            "FmaxTendonStrain": s.tendon_strain_at_max_force,
            "FmaxMuscleStrain": s.passive_strain_at_max_force,
            "KshapeActive": s.active_shape,
            "KshapePassive": s.passive_shape,
            "Af": s.force_velocity_shape,
            "Flen": s.max_lengthening_force,
            "fv_linear_extrap_threshold": L.FV_EXTRAP,
        },
    }
    done = subprocess.run([sys.executable, str(REFERENCE)], input=json.dumps(request), capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


class Sine:
    """offset + amplitude sin(omega t), as a Python callable; ``spec`` is what OpenSim's Sine gets."""

    def __init__(self, offset: float, amplitude: float, frequency: float):
        self.spec = (offset, amplitude, frequency)
        self.offset, self.amplitude, self.omega = offset, amplitude, 2 * math.pi * frequency

    def __call__(self, t: float) -> float:
        return self.offset + self.amplitude * math.sin(self.omega * t)


def _ours(base, path, excitation, a0, l0, t_end, h=1e-5, every=1000):
    p = P.packed
    s = P.muscle

    def rate(t, a, lce):
        return (activation_rate(excitation(t), a, s.activation_time_constant, s.deactivation_time_constant,
                                s.minimum_activation),
                contraction(a, lce, path(t), p, base)[0])

    a, lce, rows = a0, l0, []
    for k in range(1, round(t_end / h) + 1):
        t = (k - 1) * h
        k1 = rate(t, a, lce)
        k2 = rate(t + h / 2, a + h / 2 * k1[0], lce + h / 2 * k1[1])
        k3 = rate(t + h / 2, a + h / 2 * k2[0], lce + h / 2 * k2[1])
        k4 = rate(t + h, a + h * k3[0], lce + h * k3[1])
        a += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        lce += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        if k % every == 0:
            v, f_t, _ = contraction(a, lce, path(k * h), p, base)
            rows.append((a, lce, f_t * p[base + L.F_MAX], v))
    return np.array(rows)


@pytest.mark.parametrize(
    ("base", "path", "excitation"),
    [
        # extensor, moderate stretch-shortening at 3 Hz under a 5 Hz excitation
        (L.EXTENSOR, (0.328, 0.004, 3.0), (0.45, 0.35, 5.0)),
        # flexor, fast large stretch at low activation: lengthening branch and its linear continuation
        (L.FLEXOR, (0.330, 0.012, 6.0), (0.12, 0.10, 2.0)),
    ],
)
def test_fiber_and_activation_dynamics_match_opensim(base, path, excitation):
    path, excitation = Sine(*path), Sine(*excitation)
    a0 = excitation(0.0)
    reference = _opensim(base, "dynamics", path.spec, excitation.spec, a0)
    l0, ref = reference["l0"], np.array(reference["rows"])
    ours = _ours(base, path, excitation, a0, l0, 0.4)
    f_max = P.packed[base + L.F_MAX]
    assert np.abs(ours[:, 0] - ref[:, 0]).max() < 1e-8  # both integrate to about 1e-10
    assert np.abs(ours[:, 1] - ref[:, 1]).max() < 1e-7  # m (0.1 um of a 0.18 m fibre)
    assert np.abs(ours[:, 2] - ref[:, 2]).max() < 1e-5 * f_max  # N: 0.1 um of a stiff tendon
    assert np.abs(ours[:, 3] - ref[:, 3]).max() < 1e-5  # m/s, of fibre speeds up to about 0.3 m/s
    assert np.ptp(ref[:, 3]) > 0.05  # the fibre really moved


@pytest.mark.parametrize("a", [0.01, 0.3, 0.9])
def test_static_equilibrium_matches_opensim(a):
    path = Sine(0.331, 0.0, 1.0)  # the slider is at rest: v_mt = 0, so the fibre is static
    reference = _opensim(L.FLEXOR, "static", path.spec, (a, 0.0, 1.0), a)
    assert static_fiber_length(a, path(0.0), P.packed, L.FLEXOR) == pytest.approx(reference["l_fibre"], abs=1e-9)
