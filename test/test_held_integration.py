"""Zero-order-hold integration of sampled commands (the simulator node's step), against the scalar step and
the continuous excitation it samples."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from finger_tap.model import default_plant, load_coefficients, static_start
from finger_tap.model.dynamics import rk4_step
from finger_tap.model.simulation import integrate_held
from finger_tap.optim import default_task

DATA = Path(__file__).parent / "data"
PLANT = default_plant()
STEP = PLANT.simulation.time_step


def test_held_commands_follow_the_scalar_rk4_step():
    p = PLANT.packed
    u = np.random.default_rng(3).uniform(0.0, 1.0, (40, 2))
    x0 = static_start(PLANT, 0.0, 2.0, u[0]).array
    states = integrate_held(p, x0, u, 2, STEP)
    x = tuple(x0)
    for i, (u_f, u_e) in enumerate(u):
        for _ in range(2):
            x = rk4_step(*x, u_f, u_e, u_f, u_e, u_f, u_e, STEP, p)
        np.testing.assert_array_equal(states[i], x)


def test_midpoint_samples_held_converge_to_the_continuous_excitation():
    """Commands sampled at the middle of their hold interval: theta converges at least at first order."""
    exc = load_coefficients(DATA / "coefficients_6hz.yaml")
    task = default_task().matching(exc)
    reference = task.simulate(PLANT, exc, t_end=0.5)  # RK4 at STEP with the series at every stage time
    x0 = task.start_state(PLANT, exc).array
    errors = []
    for substeps in (4, 2, 1):
        interval = substeps * STEP
        n = round(0.5 / interval)
        commands = exc.evaluate((np.arange(n) + 0.5) * interval)
        theta = integrate_held(PLANT.packed, x0, commands, substeps, STEP)[:, 0]
        errors.append(np.max(np.abs(theta - reference.theta[substeps::substeps])))
    assert errors[-1] < 2e-3  # rad, at 0.5 ms holds
    assert errors[0] > errors[1] > errors[2] and errors[0] / errors[2] > 4.0, errors  # measured 7.3e-4, 4.7e-4, 1.2e-4


def test_commands_must_be_pairs():
    with pytest.raises(ValueError):
        integrate_held(PLANT.packed, np.zeros(6), np.zeros(3), 1, STEP)


def test_every_caller_reaches_one_compiled_kernel_whatever_its_arrays_flags():
    """The stepper passes a writable copy of the plant, the warm-ups the read-only original: two signatures had
    the simulator compile the whole model inside its first timed step on a cold cache (its commands held)."""
    code = """
import numpy as np
from finger_tap.model import default_plant, static_start
from finger_tap.model.simulation import _integrate_held, integrate_held
plant = default_plant()
x0 = static_start(plant, 0.0, 2.0, (0.1, 0.1)).array
frozen = np.zeros((3, 2)); frozen.setflags(write=False)
first = integrate_held(plant.packed, x0, np.zeros((3, 2)), 2, 0.0005)
for packed, x, u in [(plant.packed.copy(), x0.copy(), frozen), (plant.packed, first[-1], [[0.1, 0.1]])]:
    integrate_held(packed, x, u, 2, 0.0005)
print(len(_integrate_held.signatures))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and out.stdout.split() == ["1"], out.stdout + out.stderr
