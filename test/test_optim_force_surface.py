"""Force-length-velocity surface: the forward curve inverts the model's inverse force-velocity law."""

import numpy as np
import pytest

from finger_tap.model import default_plant
from finger_tap.model.muscle import active_force_length, fiber_velocity
from finger_tap.optim.force_surface import force_surface


def test_isometric_maximal_and_lengthening_points():
    s = force_surface(default_plant(), lengths=np.array([1.0]), velocities=np.array([-1.0, 0.0, 0.05, 1.0]))
    assert s.active[0, 0] == pytest.approx(0.0, abs=1e-9)  # v = -v_max: no force
    assert s.active[1, 0] == pytest.approx(1.0, abs=1e-9)  # isometric at optimal length
    assert 1.0 < s.active[2, 0] < 0.95 * 1.4  # slow lengthening: inside the band of the Thelen curve
    assert s.active[3, 0] > 0.95 * 1.4  # fast lengthening: OpenSim's linear extension past 0.95 Flen


def test_surface_points_satisfy_the_models_velocity_law():
    p = default_plant()
    s = force_surface(p)
    m = p.muscle
    for j in (5, 20, 30):
        f_l = active_force_length(s.length[j], m.active_shape)
        for i in (3, 15, 35):
            v = fiber_velocity(1.0, f_l, s.active[i, j], m.force_velocity_shape, m.max_lengthening_force)[0]
            assert v == pytest.approx(s.velocity[i], abs=1e-9)
    assert np.all(np.diff(s.active, axis=0) >= -1e-12)  # force rises with velocity
    assert np.all(s.total >= s.active - 1e-15)
