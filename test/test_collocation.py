"""Free-control collocation: small meshes at 2 and 6 Hz, checked by finger_tap's own simulator."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from finger_tap.model import State, default_plant, load_coefficients
from finger_tap.model import layout as L
from finger_tap.model.muscle import activation_rate
from finger_tap.model.table_excitation import load_excitation
from finger_tap.optim import default_task
from finger_tap.optim.collocation import excitation_of_rate
from finger_tap.optim.free_control import MeshSettings, optimize_free

CONFIG = Path(__file__).resolve().parents[1] / "config"
PLANT = default_plant()
p = PLANT.packed
TASK_6HZ = default_task().replace(frequency=6.0)


@pytest.fixture(scope="module")
def transient_2hz():
    return optimize_free(PLANT, default_task().replace(frequency=2.0), settings=MeshSettings.quick())


@pytest.fixture(scope="module")
def periodic_6hz():
    return optimize_free(PLANT, TASK_6HZ, periodic=True, settings=MeshSettings.quick())


def test_excitation_of_rate_inverts_the_model_activation_rate():
    t1, t2, a_min = p[L.T_ACT], p[L.T_DEACT], p[L.A_MIN]
    grid = np.linspace(a_min, 1.0, 41)
    for a in grid:
        for u in grid:
            r = activation_rate(u, a, t1, t2, a_min)
            assert excitation_of_rate(np.array(r), np.array(a), t1, t2) == pytest.approx(u, abs=1e-13)


def test_small_mesh_at_2hz_converges_and_its_replay_beats_the_fourier_optimum(transient_2hz):
    s = transient_2hz
    assert all(m.status == "Solve_Succeeded" for m in s.meshes)
    # the free problem contains the Fourier one: its replayed optimum can be no worse than the
    # example file's, by that file's metrics and by simulating the file here
    fourier = load_coefficients(CONFIG / "example_coefficients.yaml")
    fourier_J = yaml.safe_load((CONFIG / "example_coefficients.yaml").read_text())["metrics"]["J"]
    task = default_task().matching(fourier)
    run = task.simulate(PLANT, fourier)
    assert task.cost(run.effort, run.tracking) == pytest.approx(fourier_J, rel=1e-6)
    assert s.cost <= fourier_J
    # the collocation trajectory is the simulator's, and so is J (to the accuracy of the quick meshes' 50 intervals
    # per period, not refined to the 1e-3 rad tolerance: 0.79e-3 rad from IPOPT's cold start, 1.05e-3 warm-started
    # from the 25-interval optimum, another local optimum, 0.06 % higher in the collocation's J)
    assert s.theta_difference < 1.5e-3
    assert s.cost == pytest.approx(s.mesh.J, rel=2e-2)
    # the transcription's start: theta_d(0), theta_d'(0), a(0) = u(0), fibres static
    assert s.mesh.x[0, 0] == 0.0 and s.mesh.x[0, 1] == pytest.approx(2 * np.pi * 2.0 * 0.31)
    np.testing.assert_allclose(s.mesh.x[0, 2:4], s.mesh.u[0], atol=1e-8)
    np.testing.assert_allclose(s.replay.fiber_length[0], s.mesh.x[0, 4:6], atol=1e-9)
    # 0 <= u <= 1 (the table's rows; evaluation clips what interpolation overshoots)
    assert s.excitation.u.min() >= 0.0 and s.excitation.u.max() <= 1.0


def test_periodic_solution_ends_where_it_starts_and_so_does_its_replay(periodic_6hz):
    s = periodic_6hz
    assert s.mesh.status == "Solve_Succeeded"
    np.testing.assert_allclose(s.mesh.x[-1], s.mesh.x[0], atol=1e-9)
    np.testing.assert_allclose(s.mesh.u[-1], s.mesh.u[0], atol=1e-9)
    r = s.replay  # one period by the simulator, from the orbit's start
    end = np.concatenate([[r.theta[-1], r.omega[-1]], r.activation[-1], r.fiber_length[-1]])
    start = s.mesh.x[0]
    assert abs(end[0] - start[0]) < 2e-3  # rad
    assert abs(end[1] - start[1]) < 2e-2  # rad/s, of 2 pi f A = 11.7
    np.testing.assert_allclose(end[2:4], start[2:4], atol=1e-3)
    np.testing.assert_allclose(end[4:6], start[4:6], atol=2e-5)  # m, of the 6 mm tendon stretch at F_max
    assert r.t[-1] == pytest.approx(1.0 / 6.0)
    assert s.cost == pytest.approx(s.mesh.J, rel=1e-2)
    assert s.metrics()["start_state"] == pytest.approx(list(start))


def finger_tap(*args):
    exe = shutil.which("finger-tap", path=str(Path(sys.executable).parent)) or "finger-tap"
    return subprocess.run([exe, *args], capture_output=True, text=True, timeout=300)


def test_optimize_free_writes_a_table_that_simulate_replays_to_its_metrics(tmp_path):
    out = tmp_path / "free.yaml"
    res = finger_tap("optimize", "--free", "--periodic", "--quick", "--frequency", "6", "--out", str(out))
    assert res.returncode == 0, res.stderr
    doc = yaml.safe_load(out.read_text())
    metrics = doc["metrics"]
    assert doc["periodic"] is True and doc["frequency"] == 6.0 and doc["columns"] == ["t", "u_flexor", "u_extensor"]
    assert metrics["ipopt_status"] == "Solve_Succeeded" and metrics["mesh"] == [25, 50]
    for key in ("iterations", "J_collocation", "max_theta_difference", "solve_seconds", "start_state"):
        assert key in metrics
    # `simulate` from the orbit's start over one period reproduces the written J
    excitation = load_excitation(out)
    replay = TASK_6HZ.simulate(PLANT, excitation, start=State(np.array(metrics["start_state"])), t_end=1 / 6)
    assert TASK_6HZ.cost(replay.effort, replay.tracking) == pytest.approx(metrics["J"], rel=1e-12)
    assert "6 Hz periodic:" in res.stderr  # progress lines
    res = finger_tap("simulate", "--coefficients", str(out), "--out", str(tmp_path / "t.csv"))
    assert res.returncode == 0, res.stderr


@pytest.mark.parametrize(("args", "field"), [
    (("--free", "--seed", "1"), "--seed"),  # (--periodic alone is the Fourier periodic solve: test_periodic_cli.py)
])
def test_free_only_options_exit_2_with_one_line(tmp_path, args, field):
    res = finger_tap("optimize", "--frequency", "3", *args, "--out", str(tmp_path / "x.yaml"))
    assert res.returncode == 2
    assert field in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.yaml").exists()
