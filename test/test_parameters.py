"""Parameter files: ROS 2 format, the plant and the task read from one file, validation naming the dotted key."""

import pytest
import yaml

from finger_tap.model import ParameterError, default_plant, load_plant
from finger_tap.model.parameter_file import default_parameters_path, flatten_ros_parameters, read_parameter_file
from finger_tap.model.plant import PLANT_SCHEMA
from finger_tap.optim.task import TASK_SCHEMA, check_reachable, default_task, load_task


def test_shipped_file_holds_every_default():
    doc = yaml.safe_load(default_parameters_path().read_text())
    flat = flatten_ros_parameters(doc)
    schema = {**PLANT_SCHEMA, **TASK_SCHEMA}
    assert set(flat) == set(schema)
    for key, spec in schema.items():
        assert flat[key] == pytest.approx(spec.default), key
    assert load_plant() == default_plant() and load_task() == default_task()


def test_paper_values():
    p, t = default_plant(), default_task()
    assert (p.finger.inertia, p.finger.mass, p.finger.com_distance) == (5.9e-4, 0.065, 0.044)
    assert (p.flexor.max_isometric_force, p.extensor.max_isometric_force) == (310.5, 102.5)
    assert p.flexor.musculotendon_length_at_zero == pytest.approx(
        p.flexor.optimal_fiber_length + p.flexor.tendon_slack_length)
    assert t.duration == pytest.approx(1.5)
    assert t.n_coefficients == 15
    assert isinstance(t.cycles, int) and isinstance(t.fourier_order, int)


def _write(tmp_path, body: str):
    path = tmp_path / "p.yaml"
    path.write_text("/**:\n  ros__parameters:\n" + "".join(f"    {line}\n" for line in body.splitlines()))
    return path


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("finger:\n  massx: 1.0", "unknown parameter 'finger.massx'"),
        ("fingr:\n  mass: 1.0", "unknown parameter 'fingr.mass'"),
        ("finger:\n  mass: -0.1", "'finger.mass' must be a finite number in [0, inf] kg, got -0.1"),
        ("finger:\n  inertia: 0.0", "'finger.inertia' must be a finite number in (0, inf] kg m^2, got 0.0"),
        ("finger:\n  inertia: .nan", "'finger.inertia' must be a finite number in (0, inf] kg m^2, got nan"),
        ("flexor:\n  moment_arm: 'ten mm'", "'flexor.moment_arm' must be a finite number in (0, inf] m, got str"),
        ("extensor:\n  tendon_slack_length: 0.33",
         "'extensor.tendon_slack_length' must be shorter than the musculotendon path at theta = 0"),
        ("muscle:\n  max_lengthening_force: 1.0", "'muscle.max_lengthening_force' must be a finite number in (1.05263"),
    ],
)
def test_invalid_plant_values_name_the_key_and_range(tmp_path, body, message):
    with pytest.raises(ParameterError) as info:
        load_plant(_write(tmp_path, body))
    assert message in str(info.value)


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("task:\n  cycles: 2.5", "'task.cycles' must be an integer in [1, 1000]"),
        ("task:\n  effort_weight: 1.5", "'task.effort_weight' must be a finite number in [0, 1]"),
        ("task:\n  frequencyy: 2.0", "unknown parameter 'task.frequencyy'"),
    ],
)
def test_invalid_task_values_name_the_key_and_range(tmp_path, body, message):
    with pytest.raises(ParameterError) as info:
        load_task(_write(tmp_path, body))
    assert message in str(info.value)
    load_plant(_write(tmp_path, body))  # the plant's reader leaves the task section to the task's


def test_a_tendon_slack_over_the_task_is_a_joint_error():
    plant = default_plant().replace(**{"extensor.tendon_slack_length": 0.326})  # fine at theta = 0
    with pytest.raises(ParameterError, match="shorter than the musculotendon path over the task"):
        check_reachable(plant, default_task())  # but the path is 0.3249 m at theta = -0.31 rad
    check_reachable(plant, default_task().replace(amplitude=0.1))


def test_missing_malformed_and_binary_files(tmp_path):
    with pytest.raises(ParameterError, match="parameter file not found"):
        load_plant(tmp_path / "nope.yaml")
    with pytest.raises(ParameterError, match="a directory"):
        read_parameter_file(tmp_path)
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters: [\n")
    with pytest.raises(ParameterError, match="malformed YAML"):
        load_plant(bad)
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(ParameterError, match="not a text file"):
        load_task(binary)


def test_partial_file_keeps_other_defaults_and_variants_revalidate(tmp_path):
    path = _write(tmp_path, "task:\n  frequency: 6.0")
    assert load_task(path).frequency == 6.0 and load_plant(path) == default_plant()
    p = default_plant()
    half = p.with_mass_scale(0.5)
    assert half.finger.mass == pytest.approx(0.0325) and half.finger.inertia == pytest.approx(2.95e-4)
    strong = p.with_specific_tension(70.0)
    assert strong.extensor.max_isometric_force == pytest.approx(102.5 * 1.4)
    with pytest.raises(ParameterError, match=r"'finger.inertia' must be a finite number in \(0, inf\]"):
        p.with_mass_scale(-1.0)
    with pytest.raises(ParameterError, match="unknown task field 'frequencyy'"):
        default_task().replace(frequencyy=2.0)


def test_the_plant_is_packed_once_and_read_only():
    p = default_plant()
    assert p.packed is p.packed
    with pytest.raises(ValueError):
        p.packed[0] = 1.0


def test_numbers_are_read_as_ros_reads_them(tmp_path):
    """YAML 1.2 (rcl's) floats: an exponent without a sign is a number, not the string PyYAML 1.1 would make."""
    path = _write(tmp_path, "finger:\n  inertia: 6e-4\n  mass: 6.5e-2\nflexor:\n  max_isometric_force: 3.1e2")
    plant = load_plant(path)
    assert (plant.finger.inertia, plant.finger.mass, plant.flexor.max_isometric_force) == (6e-4, 0.065, 310.0)
