"""The periodic optimum as a user meets it: `optimize --periodic`, the file's start state, `simulate` from it."""

import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from finger_tap.model import CoefficientError, State, load_coefficients
from finger_tap.model.excitation import read_coefficient_file, save_coefficients

CONFIG = Path(__file__).resolve().parents[1] / "config"
START = {"theta": -0.0058, "omega": 10.44, "a_flexor": 0.082, "a_extensor": 0.087, "lce_flexor": 0.1766,
         "lce_extensor": 0.1755}


def finger_tap(*args):
    exe = shutil.which("finger-tap", path=str(Path(sys.executable).parent)) or "finger-tap"
    return subprocess.run([exe, *args], capture_output=True, text=True, timeout=300)


def _with_start(tmp_path, start) -> Path:
    doc = yaml.safe_load((CONFIG / "coefficients_6hz.yaml").read_text())
    doc["start"] = start
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def test_old_files_have_no_start_and_a_start_round_trips(tmp_path):
    excitation, start = read_coefficient_file(CONFIG / "coefficients_6hz.yaml", 7)
    assert start is None and excitation.frequency == 6.0
    path = tmp_path / "p.yaml"
    save_coefficients(path, excitation, {"J": 0.01}, start=State(np.array(list(START.values()))))
    back, start = read_coefficient_file(path, 7)
    assert start.as_dict() == START
    np.testing.assert_array_equal(back.flexor, excitation.flexor)
    assert load_coefficients(path, 7).frequency == 6.0  # readers that ignore the start still read the file


@pytest.mark.parametrize(("change", "message"), [
    ({"omega": math.nan}, "'start.omega' must be a finite number"),
    ({"omega": 1e4}, "'start.omega' must be in [-100, 100] rad/s, got 10000.0"),
    ({"a_flexor": 1.5}, "'start.a_flexor' must be in [0, 1], got 1.5"),
    ({"lce_extensor": -0.1}, "'start.lce_extensor' must be in [0.001, 1] m"),
    ({"theta": "up"}, "'start.theta' must be a finite number"),
])
def test_a_bad_start_is_rejected_naming_the_field_and_range(tmp_path, change, message):
    path = _with_start(tmp_path, {**START, **change})
    with pytest.raises(CoefficientError) as info:
        load_coefficients(path, 7)
    assert message in str(info.value)
    res = finger_tap("simulate", "--coefficients", str(path), "--out", str(tmp_path / "x.csv"))
    assert res.returncode == 2 and message in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_a_start_must_name_all_six_states(tmp_path):
    path = _with_start(tmp_path, {"theta": 0.0})
    with pytest.raises(CoefficientError, match="'start' must map each of theta, omega"):
        load_coefficients(path, 7)


@pytest.mark.slow
def test_optimize_periodic_writes_a_start_that_simulate_holds_for_a_minute(tmp_path):
    out = tmp_path / "p.yaml"
    res = finger_tap("optimize", "--frequency", "6", "--periodic", "--quick", "--out", str(out))
    assert res.returncode == 0, res.stderr
    doc = yaml.safe_load(out.read_text())
    assert set(doc["start"]) == set(START) and doc["metrics"]["periodicity_error"] <= 1e-9
    assert 0.0 < doc["metrics"]["largest_multiplier"] < 1.0
    assert doc["metrics"]["J"] < doc["metrics"]["transient_J"]
    res = finger_tap("simulate", "--coefficients", str(out), "--t-end", "60", "--dt-out", "0.001", "--window", "1",
                     "--out", str(tmp_path / "t.csv"))
    assert res.returncode == 0, res.stderr
    assert "start: the file's start state" in res.stdout
    line = next(line for line in res.stdout.splitlines() if line.startswith("tracking RMS per 1 s window"))
    rms = np.array([float(item.split(":")[1]) for item in line.split("deg: ")[1].split()])
    assert rms.size == 60
    # a steady rhythm: every window within 2 % of the first (the transient optimum drifts 0.59 -> 3.87 deg)
    assert np.all(np.abs(rms / rms[0] - 1.0) < 0.02)
    offline = math.degrees(0.31 * math.sqrt(doc["metrics"]["J2"]))
    assert rms[0] == pytest.approx(offline, rel=0.02)
