"""Cross-check of the muscle against OpenSim 4.6's own Thelen2003Muscle (the field's reference).

One muscle spans a prescribed slider, so its path length l_mt(t) is known; both
implementations integrate activation and fibre length under the same excitation, from
the same initial fibre length, and must agree to integration accuracy.
"""

import math
import os

import numpy as np
import pytest

from finger_tap.model import default_plant
from finger_tap.model import layout as L
from finger_tap.model.muscle import activation_rate, contraction, static_fiber_length

_ENVIRONMENT = dict(os.environ)
osim = pytest.importorskip("opensim")
# `import opensim` overwrites LD_LIBRARY_PATH (and PATH) in os.environ, which would take the ROS
# libraries away from every process the rest of the test session starts: put them back.
os.environ.clear()
os.environ.update(_ENVIRONMENT)
osim.Logger.removeFileSink()  # no opensim.log in the working directory
osim.Logger.setLevelString("Warn")

P = default_plant()


def _opensim_muscle(base: int, path, excitation, a0: float, prescribed: bool = True):
    """Model with one Thelen2003Muscle along a slider; returns (model, muscle, state)."""
    m_params = P.flexor if base == L.FLEXOR else P.extensor
    s = P.muscle
    model = osim.Model()
    model.setGravity(osim.Vec3(0, 0, 0))
    body = osim.Body("block", 1.0, osim.Vec3(0), osim.Inertia(1, 1, 1))
    model.addBody(body)
    joint = osim.SliderJoint("slider", model.getGround(), body)
    model.addJoint(joint)
    muscle = osim.Thelen2003Muscle("m", m_params.max_isometric_force, m_params.optimal_fiber_length,
                                   m_params.tendon_slack_length, 0.0)
    muscle.addNewPathPoint("origin", model.getGround(), osim.Vec3(0, 0, 0))
    muscle.addNewPathPoint("insertion", body, osim.Vec3(0, 0, 0))
    for name, value in {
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
    }.items():
        getattr(muscle, f"set_{name}")(value)
    model.addForce(muscle)
    coordinate = joint.updCoordinate()
    coordinate.setDefaultValue(path(0.0))
    if prescribed:
        coordinate.setPrescribedFunction(path.opensim)
        coordinate.setDefaultIsPrescribed(True)
    controller = osim.PrescribedController()
    controller.addActuator(muscle)
    controller.prescribeControlForActuator("m", excitation.opensim)
    model.addController(controller)
    state = model.initSystem()
    muscle.setActivation(state, a0)
    return model, muscle, state


class Sine:
    """offset + amplitude sin(omega t), as a Python callable and as an OpenSim Function."""

    def __init__(self, offset: float, amplitude: float, frequency: float):
        self.offset, self.amplitude, self.omega = offset, amplitude, 2 * math.pi * frequency
        self.opensim = osim.Sine(amplitude, self.omega, 0.0, offset)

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
    model, muscle, state = _opensim_muscle(base, path, excitation, a0)
    model.equilibrateMuscles(state)
    l0 = muscle.getFiberLength(state)
    manager = osim.Manager(model)
    manager.setIntegratorAccuracy(1e-10)
    state.setTime(0.0)
    manager.initialize(state)
    ref = []
    for t in np.arange(1, 41) * 0.01:
        state = manager.integrate(t)
        model.realizeDynamics(state)
        ref.append((muscle.getActivation(state), muscle.getFiberLength(state), muscle.getTendonForce(state),
                    muscle.getFiberVelocity(state)))
    ref = np.array(ref)
    ours = _ours(base, path, excitation, a0, l0, 0.4)
    f_max = P.packed[base + L.F_MAX]
    assert np.abs(ours[:, 0] - ref[:, 0]).max() < 1e-8  # both integrate to about 1e-10
    assert np.abs(ours[:, 1] - ref[:, 1]).max() < 1e-7  # m (0.1 um of a 0.18 m fibre)
    assert np.abs(ours[:, 2] - ref[:, 2]).max() < 1e-5 * f_max  # N: 0.1 um of a stiff tendon
    assert np.abs(ours[:, 3] - ref[:, 3]).max() < 1e-5  # m/s, of fibre speeds up to about 0.3 m/s
    assert np.ptp(ref[:, 3]) > 0.05  # the fibre really moved


@pytest.mark.parametrize("a", [0.01, 0.3, 0.9])
def test_static_equilibrium_matches_opensim(a):
    path = Sine(0.331, 0.0, 1.0)
    model, muscle, state = _opensim_muscle(L.FLEXOR, path, Sine(a, 0.0, 1.0), a, prescribed=False)
    model.equilibrateMuscles(state)  # the slider is at rest: v_mt = 0, so the fibre is static
    assert static_fiber_length(a, path(0.0), P.packed, L.FLEXOR) == pytest.approx(
        muscle.getFiberLength(state), abs=1e-9)
