"""Exact derivatives: one gradient and one Gauss-Newton Jacobian against one simulation and finite differences."""

from __future__ import annotations

import os
import statistics
import time
from pathlib import Path

import numpy as np

from finger_tap.model import default_plant, load_coefficients
from finger_tap.model.sensitivity import _adjoint, _record, _tangent
from finger_tap.optim import BatchSimulator, default_task
from finger_tap.optim.derivatives import TaskDerivatives
from finger_tap.optim.objective import Objective

DATA = Path(__file__).resolve().parents[1] / "test" / "data"
#: Target: an exact gradient costs at most this many simulations of the same horizon.
TARGET = 5.0
#: Step of the difference batches the exact derivatives replaced (the solver before issue 14).
FD_STEP = 1e-6


def _forward_difference_gradient(objective: Objective, x: np.ndarray) -> tuple[float, np.ndarray]:
    """J(x) and dJ/dx by forward differences along the coefficient axes: one batch of 31 simulations."""
    j = objective.costs(np.vstack([x, x + FD_STEP * np.eye(x.size)]))
    return float(j[0]), (j[1:] - j[0]) / FD_STEP


def _central_difference_jacobian(objective: Objective, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Residuals r(x) and dr/dx by central differences: one batch of 61 simulations."""
    eye = FD_STEP * np.eye(x.size)
    r = objective.residuals(np.vstack([x, x + eye, x - eye]))
    return r[0], (r[1 : x.size + 1] - r[x.size + 1 :]).T / (2.0 * FD_STEP)


def _median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times)


def _load() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3]) if Path("/proc/loadavg").exists() else "n/a"


def _passes(td: TaskDerivatives, linear: np.ndarray, repeats: int) -> dict[str, float]:
    """Median ms of the recording, adjoint and 30-direction tangent passes on their own (the profile)."""
    u = np.ascontiguousarray(td.basis @ linear.T)
    x0, dx0 = td.start(linear)
    states = np.empty((td.n_steps + 1, 6))
    args = (td.packed, u, td.step, x0, td.theta_d, td.amplitude, states, td.effort_weight, np.inf)
    _, _, partials, substeps = _record(*args)
    sens = np.empty((td.n_steps + 1, 3, dx0.shape[1]))
    return {
        "record": _median_ms(lambda: _record(*args), repeats),
        "adjoint": _median_ms(lambda: _adjoint(partials, substeps, td.step, states, td.theta_d, td.amplitude),
                              repeats),
        "tangent": _median_ms(lambda: _tangent(partials, substeps, td.basis, td.step, dx0.copy(), sens), repeats),
    }


def _report(frequency: int) -> None:
    """Time and print one frequency's figures at its optimum."""
    plant, task = default_plant(), default_task().replace(frequency=float(frequency))
    sim = BatchSimulator(plant, task)
    objective = Objective(plant, task)
    td = TaskDerivatives.of(plant, task)
    linear = load_coefficients(DATA / f"coefficients_{frequency}hz.yaml").linear
    x = linear.ravel()
    one = linear[None]
    exact = td.cost_gradient(linear).gradient.ravel()  # compiles on a cold cache
    td.residual_jacobian(linear)
    _, fd = _forward_difference_gradient(objective, x)
    _central_difference_jacobian(objective, x)
    repeats = 60 if frequency == 2 else 150
    t_sim = _median_ms(lambda: sim.costs(one), 3 * repeats)
    t_grad = _median_ms(lambda: td.cost_gradient(linear), repeats)
    t_gn = _median_ms(lambda: td.residual_jacobian(linear), repeats)
    t_fd31 = _median_ms(lambda: _forward_difference_gradient(objective, x), repeats // 3)
    t_fd61 = _median_ms(lambda: _central_difference_jacobian(objective, x), repeats // 3)
    passes = _passes(td, linear, repeats)
    print(f"\n{frequency} Hz, {task.cycles:g} cycles, {sim.grid.n_steps} steps of {sim.grid.step * 1e3:.3g} ms "
          f"(optimum of test/data/coefficients_{frequency}hz.yaml):")
    print(f"  one simulation (BatchSimulator.costs, 1 set):        {t_sim:7.3f} ms")
    print(f"  exact gradient of J1, J2 (adjoint):                  {t_grad:7.3f} ms = {t_grad / t_sim:4.2f} "
          f"simulations (target <= {TARGET:g})")
    print(f"  exact Gauss-Newton Jacobian (tangent, 30 dirs):      {t_gn:7.3f} ms = {t_gn / t_sim:4.2f} simulations")
    print(f"  forward-difference gradient, batch of 31:            {t_fd31:7.3f} ms = {t_fd31 / t_grad:4.1f} x the "
          "exact gradient")
    print(f"  central-difference residual Jacobian, batch of 61:   {t_fd61:7.3f} ms = {t_fd61 / t_gn:4.1f} x the "
          "exact Jacobian")
    print(f"  profile: recording pass (states + stage Jacobians) {passes['record']:.3f} ms, adjoint pass "
          f"{passes['adjoint']:.3f} ms, tangent pass (30 directions) {passes['tangent']:.3f} ms; a tangent "
          f"gradient (record + tangent) would be {(passes['record'] + passes['tangent']) / t_sim:.2f} simulations")
    print(f"  forward differences (step {FD_STEP:g}) vs exact gradient: max |diff| / max |g| = "
          f"{np.abs(fd - exact).max() / np.abs(exact).max():.2e}")


def main() -> None:
    print(f"load average at start: {_load()} ({os.cpu_count()} cores; exact derivatives run on one, "
          "finite-difference batches on all)")
    for frequency in (2, 6):
        _report(frequency)
    print(f"\nload average at end: {_load()}")


if __name__ == "__main__":
    main()
