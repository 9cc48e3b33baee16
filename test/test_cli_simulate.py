"""`finger-tap simulate` as a user runs it: the installed console script in a subprocess."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).parent / "data"
COLUMNS = ("t,theta,omega,theta_desired,u_flexor,u_extensor,a_flexor,a_extensor,lce_flexor,lce_extensor,"
           "vce_flexor,vce_extensor,force_flexor,force_extensor")


def finger_tap(*args, cwd=None):
    exe = shutil.which("finger-tap", path=str(Path(sys.executable).parent)) or "finger-tap"
    return subprocess.run([exe, *args], capture_output=True, text=True, cwd=cwd, timeout=120)


def test_round_trip_csv_and_printed_costs(tmp_path):
    out = tmp_path / "traj.csv"
    res = finger_tap("simulate", "--coefficients", str(DATA / "coefficients_2hz.yaml"), "--out", str(out))
    assert res.returncode == 0, res.stderr
    header = out.read_text().splitlines()[0]
    assert header == COLUMNS
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape == (3001, 14)  # 1.5 s at the 0.5 ms step
    assert data[-1, 0] == pytest.approx(1.5)
    printed = dict(line.split("=")[0:2] for line in res.stdout.splitlines() if "=" in line and "(" in line)
    j1 = float(printed["J1 "].split()[0])
    j2 = float(printed["J2 "].split()[0])
    j = float(printed["J  "].split()[0])
    # the printed costs are the integrals of the written trajectory (trapezoid on its grid)
    t, theta, theta_d, a = data[:, 0], data[:, 1], data[:, 3], data[:, 6:8]
    assert j1 == pytest.approx(np.trapezoid((a**2).sum(axis=1), t) / 1.5, rel=1e-5)
    assert j2 == pytest.approx(np.trapezoid(((theta - theta_d) / 0.31) ** 2, t) / 1.5, rel=1e-5)
    assert j == pytest.approx(0.1 * j1 + 0.9 * j2, rel=1e-5)
    assert "wall time" in res.stdout


def test_options_change_the_run(tmp_path):
    out = tmp_path / "traj.csv"
    res = finger_tap("simulate", "--coefficients", str(DATA / "coefficients_6hz.yaml"), "--t-end", "0.2",
                     "--theta0", "0.1", "--omega0", "0", "--dt-out", "0.01", "--out", str(out))
    assert res.returncode == 0, res.stderr
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    np.testing.assert_allclose(data[:, 0], np.arange(21) * 0.01, atol=1e-12)
    assert data[0, 1] == 0.1 and data[0, 2] == 0.0
    # theta_desired is the 6 Hz task from the coefficient file
    np.testing.assert_allclose(data[:, 3], 0.31 * np.sin(2 * np.pi * 6.0 * data[:, 0]), atol=1e-12)


def _bad_coefficients(tmp_path, text):
    path = tmp_path / "c.yaml"
    path.write_text(text)
    return path


ZEROS = ", ".join(["0"] * 14)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("frequency: 2\nflexor: [0.1, 0\n", "malformed YAML"),
        (f"frequency: 2\nflexor: [0.1, {', '.join(['0'] * 13)}]\nextensor: [0.1, {ZEROS}]\n",
         "'flexor' must have 15 coefficients, got 14"),
        (f"frequency: 2\nflexor: [.nan, {ZEROS}]\nextensor: [0.1, {ZEROS}]\n", "'flexor' coefficients must be finite"),
        (f"frequency: 2\nflexor: [0.1, {ZEROS}]\nextensor: [0.1, 0.3, {', '.join(['0'] * 13)}]\n",
         "'extensor' excitation must stay in [0, 1]"),
    ],
)
def test_bad_coefficients_exit_2_with_one_line(tmp_path, text, needle):
    res = finger_tap("simulate", "--coefficients", str(_bad_coefficients(tmp_path, text)),
                     "--out", str(tmp_path / "x.csv"))
    assert res.returncode == 2
    assert needle in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr
    assert not (tmp_path / "x.csv").exists()


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--t-end", "-1"], "--t-end must be a positive finite number"),
        (["--theta0", "nan"], "--theta0 must be a finite number"),
        (["--params", "/nonexistent/p.yaml"], "parameter file not found"),
        (["--coefficients", "/nonexistent/c.yaml"], "coefficient file not found"),
    ],
)
def test_bad_options_exit_2(tmp_path, extra, needle):
    args = ["simulate", "--coefficients", str(DATA / "coefficients_2hz.yaml"), "--out", str(tmp_path / "x.csv")]
    res = finger_tap(*args, *extra)
    assert res.returncode == 2, res.stderr
    assert needle in res.stderr and "Traceback" not in res.stderr


def test_bad_parameter_file_exits_2(tmp_path):
    params = tmp_path / "p.yaml"
    params.write_text("/**:\n  ros__parameters:\n    finger:\n      mass: -1\n")
    res = finger_tap("simulate", "--coefficients", str(DATA / "coefficients_2hz.yaml"), "--params", str(params),
                     "--out", str(tmp_path / "x.csv"))
    assert res.returncode == 2
    assert "'finger.mass' must be a finite number in [0, inf] kg, got -1" in res.stderr


def test_help_for_every_subcommand():
    from finger_tap.cli import COMMANDS

    res = finger_tap("--help")
    assert res.returncode == 0
    for name in COMMANDS:
        assert name in res.stdout
        sub = finger_tap(name, "--help")
        assert sub.returncode == 0 and "usage: finger-tap " + name in sub.stdout, sub.stderr
    assert "--dt-out" in finger_tap("simulate", "--help").stdout


def test_simulate_runs_where_rclpy_cannot_load(tmp_path):
    # The numerics and the offline commands must not need ROS: with the ROS libraries off the
    # loader path, rclpy fails to import, and `finger-tap simulate` still works.
    env = {**os.environ, "_ROS_WHEELS_BOOTSTRAP_COMPLETE": "1", "LD_LIBRARY_PATH": ""}
    probe = subprocess.run([sys.executable, "-c", "import rclpy"], env=env, capture_output=True, timeout=60)
    assert probe.returncode != 0
    exe = shutil.which("finger-tap", path=str(Path(sys.executable).parent))
    res = subprocess.run([exe, "simulate", "--coefficients", str(DATA / "coefficients_2hz.yaml"), "--t-end", "0.1",
                          "--out", str(tmp_path / "t.csv")], env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
