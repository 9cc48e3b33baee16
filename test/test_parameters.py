"""Parameter files: ROS 2 format, defaults, validation messages naming the dotted key."""

import pytest
import yaml

from finger_tap.model import ParameterError, defaults, load_parameters
from finger_tap.model.parameters import SCHEMA, default_parameters_path, flatten_ros_parameters


def test_shipped_file_holds_every_default():
    doc = yaml.safe_load(default_parameters_path().read_text())
    flat = flatten_ros_parameters(doc)
    assert set(flat) == set(SCHEMA)
    for key, spec in SCHEMA.items():
        assert flat[key] == pytest.approx(spec.default), key
    assert load_parameters() == defaults()


def test_paper_values():
    p = defaults()
    assert (p.finger.inertia, p.finger.mass, p.finger.com_distance) == (5.9e-4, 0.065, 0.044)
    assert (p.flexor.max_isometric_force, p.extensor.max_isometric_force) == (310.5, 102.5)
    assert p.flexor.musculotendon_length_at_zero == pytest.approx(
        p.flexor.optimal_fiber_length + p.flexor.tendon_slack_length)
    assert p.task.duration == pytest.approx(1.5)
    assert p.task.n_coefficients == 15


def _write(tmp_path, body: str):
    path = tmp_path / "p.yaml"
    path.write_text("/**:\n  ros__parameters:\n" + "".join(f"    {line}\n" for line in body.splitlines()))
    return path


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("finger:\n  massx: 1.0", "unknown parameter 'finger.massx'"),
        ("finger:\n  mass: -0.1", "'finger.mass' must be a finite number in [0, inf] kg, got -0.1"),
        ("finger:\n  inertia: 0.0", "'finger.inertia' must be a finite number in (0, inf] kg m^2, got 0.0"),
        ("finger:\n  inertia: .nan", "'finger.inertia' must be a finite number in (0, inf] kg m^2, got nan"),
        ("flexor:\n  moment_arm: 'ten mm'", "'flexor.moment_arm' must be a finite number in (0, inf] m, got str"),
        ("task:\n  cycles: 2.5", "'task.cycles' must be an integer in [1, 1000]"),
        ("task:\n  effort_weight: 1.5", "'task.effort_weight' must be a finite number in [0, 1]"),
        ("extensor:\n  tendon_slack_length: 0.33",
         "'extensor.tendon_slack_length' must be shorter than the musculotendon path"),
        ("muscle:\n  max_lengthening_force: 1.0", "'muscle.max_lengthening_force' must be a finite number in (1.05263"),
    ],
)
def test_invalid_values_name_the_key_and_range(tmp_path, body, message):
    with pytest.raises(ParameterError) as info:
        load_parameters(_write(tmp_path, body))
    assert message in str(info.value)


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ParameterError, match="parameter file not found"):
        load_parameters(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters: [\n")
    with pytest.raises(ParameterError, match="malformed YAML"):
        load_parameters(bad)


def test_partial_file_keeps_other_defaults_and_variants_revalidate(tmp_path):
    p = load_parameters(_write(tmp_path, "task:\n  frequency: 6.0"))
    assert p.task.frequency == 6.0 and p.finger == defaults().finger
    half = p.with_mass_scale(0.5)
    assert half.finger.mass == pytest.approx(0.0325) and half.finger.inertia == pytest.approx(2.95e-4)
    strong = p.with_specific_tension(70.0)
    assert strong.extensor.max_isometric_force == pytest.approx(102.5 * 1.4)
    with pytest.raises(ParameterError, match=r"'finger.inertia' must be a finite number in \(0, inf\]"):
        p.with_mass_scale(-1.0)
