"""Excitation tables: interpolation, the YAML table file, and `finger-tap simulate` replaying one."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from finger_tap.model import Excitation, default_plant
from finger_tap.model.table_excitation import TableError, TableExcitation, load_excitation, save_table
from finger_tap.optim import default_task

CONFIG = Path(__file__).resolve().parents[1] / "config"


def finger_tap(*args):
    exe = shutil.which("finger-tap", path=str(Path(sys.executable).parent)) or "finger-tap"
    return subprocess.run([exe, *args], capture_output=True, text=True, timeout=120)


def _table(interpolation="quadratic", periodic=False, frequency=2.0):
    t = np.linspace(0.0, 1.0 / frequency, 9)
    u = np.column_stack([0.2 + 0.5 * (t * frequency) ** 2, 0.9 - 0.6 * t * frequency])
    return TableExcitation(frequency, t, u, 0.31, interpolation, periodic).validated()


def test_quadratic_and_linear_interpolation_are_exact_for_their_degree():
    table = _table("quadratic")
    t = np.linspace(0.0, 0.5, 101)
    np.testing.assert_allclose(table.evaluate(t), np.column_stack([0.2 + 0.5 * (2 * t) ** 2, 0.9 - 1.2 * t]),
                               atol=1e-14)
    linear = _table("linear")
    np.testing.assert_allclose(linear.evaluate(t)[:, 1], 0.9 - 1.2 * t, atol=1e-14)


def test_periodic_tables_repeat_and_others_end():
    periodic = _table(periodic=True)
    t = np.linspace(0.0, 0.5, 7)
    np.testing.assert_allclose(periodic.evaluate(t + 1.0), periodic.evaluate(t), atol=1e-12)
    with pytest.raises(ValueError, match="outside"):
        _table().evaluate([0.6])


def test_interpolated_values_are_clipped_to_the_bounds():
    t = np.array([0.0, 0.25, 0.5])
    table = TableExcitation(2.0, t, np.array([[0.0, 1.0], [1.0, 0.0], [0.0, 1.0]])).validated()
    u = table.evaluate(np.linspace(0.0, 0.5, 201))
    assert u.min() >= 0.0 and u.max() <= 1.0


def test_table_file_round_trip_and_detection_by_content(tmp_path):
    table = _table()
    path = tmp_path / "free.txt"  # the extension says nothing: the content does
    save_table(path, table, {"ipopt_status": "Solve_Succeeded", "mesh": [75, 150], "J": 1e-3})
    loaded = load_excitation(path)
    assert isinstance(loaded, TableExcitation)
    assert (loaded.frequency, loaded.amplitude, loaded.interpolation, loaded.periodic) == (2.0, 0.31, "quadratic",
                                                                                           False)
    np.testing.assert_array_equal(loaded.t, table.t)
    np.testing.assert_array_equal(loaded.u, table.u)
    assert isinstance(load_excitation(CONFIG / "example_coefficients.yaml", 7), Excitation)
    plant, task = default_plant(), default_task()
    assert task.simulate(plant, loaded, t_end=0.5).tracking == task.simulate(plant, table, t_end=0.5).tracking


def test_simulate_command_replays_a_table_as_the_library_does(tmp_path):
    path = tmp_path / "free.yaml"
    save_table(path, _table())
    res = finger_tap("simulate", "--coefficients", str(path), "--t-end", "0.5", "--out", str(tmp_path / "t.csv"))
    assert res.returncode == 0, res.stderr
    printed = float(next(line for line in res.stdout.splitlines() if line.startswith("J  =")).split()[2])
    task = default_task().matching(_table())
    run = task.simulate(default_plant(), _table(), t_end=0.5)
    assert printed == pytest.approx(task.cost(run.effort, run.tracking), rel=1e-5)


GOOD = "frequency: 2.0\ncolumns: [t, u_flexor, u_extensor]\n"
ROWS = "table:\n- [0.0, 0.1, 0.2]\n- [0.25, 0.1, 0.2]\n- [0.5, 0.1, 0.2]\n"


@pytest.mark.parametrize(("text", "field"), [
    ("frequency: 2.0\ncolumns: [t, u_flexor, u_extensor]\ntable: 3\n", "'table'"),
    (GOOD.replace("frequency: 2.0", "frequency: -2") + ROWS, "'frequency'"),
    (GOOD.replace("u_flexor, u_extensor", "u_extensor, u_flexor") + ROWS, "'columns'"),
    (ROWS, "missing key 'frequency'"),
    (GOOD + ROWS + "speed: 3\n", "unknown key 'speed'"),
    (GOOD + ROWS.replace("0.25,", "0.6,"), "'table' times"),
    (GOOD + ROWS.replace("0.1, 0.2]\n- [0.5", "1.5, 0.2]\n- [0.5"), "'table' excitations"),
    (GOOD + ROWS + "- [0.75, 0.1, 0.2]\n", "odd number"),
    (GOOD + "interpolation: cubic\n" + ROWS, "'interpolation'"),
    (GOOD + "periodic: yes please\n" + ROWS, "'periodic'"),
    (GOOD + "periodic: true\n" + ROWS.replace("0.5,", "0.4,"), "one period"),
    (GOOD + "table:\n- [0.0, 0.1]\n", "'table' must be a list of rows"),
    (GOOD + ROWS + "metrics: 3\n", "'metrics'"),
])
def test_bad_tables_exit_2_with_one_line_naming_the_field(tmp_path, text, field):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(TableError, match=field.replace("'", ".")):
        load_excitation(path)
    res = finger_tap("simulate", "--coefficients", str(path), "--out", str(tmp_path / "x.csv"))
    assert res.returncode == 2
    assert field in res.stderr and len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr
    assert not (tmp_path / "x.csv").exists()


def test_simulating_beyond_a_table_is_an_input_error(tmp_path):
    path = tmp_path / "free.yaml"
    save_table(path, _table())
    res = finger_tap("simulate", "--coefficients", str(path), "--t-end", "0.7", "--out", str(tmp_path / "x.csv"))
    assert res.returncode == 2 and "--t-end" in res.stderr
