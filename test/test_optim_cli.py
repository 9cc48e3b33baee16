"""`finger-tap optimize` as a user runs it."""

import dataclasses
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from finger_tap.model import default_plant, load_coefficients
from finger_tap.optim import SolveSettings, default_task, optimize


def finger_tap(*args):
    exe = shutil.which("finger-tap", path=str(Path(sys.executable).parent)) or "finger-tap"
    return subprocess.run([exe, *args], capture_output=True, text=True, timeout=300)


@pytest.mark.slow
def test_optimize_writes_a_coefficient_file_with_metrics(tmp_path):
    out = tmp_path / "c.yaml"
    res = finger_tap("optimize", "--frequency", "3", "--quick", "--amplitude", "0.2", "--mass-scale", "0.8",
                     "--seed", "2", "--out", str(out))
    assert res.returncode == 0, res.stderr
    excitation = load_coefficients(out, order=7)
    assert excitation.frequency == 3.0 and excitation.amplitude == 0.2
    doc = yaml.safe_load(out.read_text())
    assert excitation.bound_violation(samples=20000) <= 1e-6  # the bound, on 20000 samples, not the repair's own 1500
    printed = dict(line.split(": ", 1) for line in res.stdout.splitlines() if ": " in line and "->" not in line)
    assert float(printed["J"]) == pytest.approx(doc["metrics"]["J"], rel=1e-5)
    assert "3 Hz:" in res.stderr  # progress lines
    # --mass-scale: the file's J is the cost of its coefficients on the scaled plant, not on the default one
    plant, task = default_plant(), default_task().replace(frequency=3.0, amplitude=0.2)
    scaled = task.simulate(plant.with_mass_scale(0.8), excitation)
    assert task.cost(scaled.effort, scaled.tracking) == pytest.approx(doc["metrics"]["J"], rel=1e-9)
    default = task.simulate(plant, excitation)
    assert task.cost(default.effort, default.tracking) > 1.1 * doc["metrics"]["J"]
    # --seed: the same solve in process gives these coefficients with seed 2 only
    settings = SolveSettings.quick()
    for seed, same in ((2, True), (0, False)):
        solved = optimize(plant.with_mass_scale(0.8), task, settings=dataclasses.replace(settings, seed=seed))
        assert np.array_equal(solved.excitation.extensor, excitation.extensor) == same, seed


@pytest.mark.parametrize("args, field", [
    (("--frequency", "-1"), "task.frequency"),
    (("--frequency", "3", "--mass-scale", "0"), "--mass-scale"),
    (("--frequency", "3", "--amplitude", "3"), "task.amplitude"),
    (("--frequency", "3", "--seed", "-4"), "--seed"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, args, field):
    res = finger_tap("optimize", *args, "--out", str(tmp_path / "x.yaml"))
    assert res.returncode == 2
    assert field in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.yaml").exists()
