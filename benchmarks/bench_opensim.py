"""Forward simulation against OpenSim 4.6: wall per simulated second on the same finger, agreement, profile.

The same finger in both: finger_tap's default plant (config/finger.yaml) driven by the 6 Hz optimum
(config/coefficients_6hz.yaml) from the task's start state (theta_d(0), theta_d'(0), a = u(0), fibres in
static equilibrium), for T_END = 1.5 s (9 cycles). OpenSim builds it in a child process
(benchmarks/opensim_finger.py; OpenSim's Moco bundles a libcasadi that cannot share a process with the
casadi wheel finger_tap.optim loads): one body on a PinJoint, gravity through the body's centre of mass,
two Thelen2003Muscle actuators on FunctionBasedPaths whose length is the LinearFunction
l_MT0 -/+ r theta of the joint angle (finger_tap's musculotendon_length exactly; the child prints its
length and moment arm at several angles and this module checks them), the excitations as the Fourier
series itself (ExpressionBasedFunction of time) through a PrescribedController. The same path as a
GeometryPath over a WrapCylinder of radius r (the construct a hand model would use) is timed too.

Printed: OpenSim's wall per simulated second (Manager.integrate, RungeKuttaMerson, accuracy 1e-5 and
1e-7, median and least of OPENSIM_REPEATS runs from a fresh Manager, nothing recorded), finger_tap's
(fixed-step RK4 at the plant's 0.5 ms step, ``Task.simulate`` for the full trajectory, median and least of
FINGER_TAP_REPEATS runs after a warm-up call so numba's compile is excluded), the ratio of medians and of
the least (the least is the one a loaded machine disturbs less; issue 14 aims for 100x), each one's theta
error against OpenSim at accuracy 1e-9, the RMS and max theta difference between finger_tap and that
reference (deg, every 1 ms) as an independent agreement check, and a split of where finger_tap's time goes
(the compiled RK4 kernel, its derivatives() calls, the excitation series, the muscle outputs, Python).

Semantics. One difference, found by this benchmark: OpenSim 4.6's Thelen2003Muscle uses the excitation
unclamped in its activation dynamics, da/dt = (u - a)/tau(a) (u = -0.05 or 1.2 enter as they are), and clamps
only the activation to [minimum_activation = 0.01, 1] (the state itself may sink below the floor); finger_tap
clamps u to [a_min, 1] as well (MODEL.md, "Activation dynamics", says OpenSim does). The 6 Hz optimum's flexor
excitation dips below 0.01, so the OpenSim runs that are timed and compared get the excitation clamped to
[a_min, 1] before the muscle (min(1, max(a_min, series))), which makes them finger_tap's model; the unclamped
run is timed and compared too. The same otherwise: no fibre damping in either (Thelen2003Muscle has none; that
is Millard2012EquilibriumMuscle's), zero pennation at optimum (OpenSim's fixed-width pennation model keeps it
0, cos = 1), the same Thelen curves (the parameters are passed one to one; fv_linear_extrap_threshold 0.95),
no joint limit (the coordinate's range is set wide and is not clamped). OpenSim stops a fibre at a minimum
length (not reached here), takes the inertia about the centre of mass (I - m d^2 is passed), and controls
the error of every state adaptively where finger_tap takes fixed steps.
"""

from __future__ import annotations

import cProfile
import importlib.util
import json
import math
import pstats
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numba import njit

from finger_tap.model import Excitation, Plant, State, default_plant, load_coefficients
from finger_tap.model import layout as L
from finger_tap.model.dynamics import derivatives
from finger_tap.model.simulation import TimeGrid, _integrate
from finger_tap.optim import default_task
from finger_tap.optim.task import Task

ROOT = Path(__file__).resolve().parents[1]
CHILD = Path(__file__).with_name("opensim_finger.py")
COEFFICIENTS = ROOT / "config" / "coefficients_6hz.yaml"
T_END = 1.5  #: s simulated
ACCURACIES = (1e-5, 1e-7)  #: OpenSim integrator accuracies timed
REFERENCE_ACCURACY = 1e-9  #: OpenSim's accuracy for the reference trajectory both are compared with
OPENSIM_REPEATS = 5
FINGER_TAP_REPEATS = 40
CHECK_ANGLES = (-1.0, -0.6, -0.31, 0.0, 0.31, 0.6, 1.0)  #: rad, where the paths' length and moment arm are checked
TARGET_RATIO = 100.0


def _wall_seconds(fn: Callable[[], object], repeats: int) -> list[float]:
    """Wall seconds of each of ``repeats`` calls of fn."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return times


def _load() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3]) if Path("/proc/loadavg").exists() else "n/a"


def opensim_request(plant: Plant, excitation: Excitation, start: State, t_end: float, accuracy: float,
                    path: str = "function", repeats: int = 1, clamp: bool = True) -> dict:
    """The child's request (benchmarks/opensim_finger.py docstring) for this plant, excitation and start.

    ``clamp``: the excitation clamped to [a_min, 1] before it reaches OpenSim's muscle, as finger_tap clamps it
    (OpenSim's Thelen2003Muscle uses it unclamped).
    """
    m = plant.muscle

    def muscle(spec, sign: int) -> dict:
        return {"max_isometric_force": spec.max_isometric_force, "optimal_fiber_length": spec.optimal_fiber_length,
                "tendon_slack_length": spec.tendon_slack_length, "pennation_angle_at_optimal": 0.0,
                "moment_arm": spec.moment_arm, "path_sign": sign,
                "musculotendon_length_at_zero": spec.musculotendon_length_at_zero}

    return {
        "body": {"mass": plant.finger.mass, "inertia": plant.finger.inertia, "com_distance": plant.finger.com_distance,
                 "gravity": plant.finger.gravity},
        "joint": {"stiffness": 0.0, "damping": 0.0},  # finger_tap's joint has neither
        # the path signs of finger_tap's packed plant: the flexor shortens in flexion
        "muscles": {"flexor": muscle(plant.flexor, int(plant.packed[L.FLEXOR + L.PATH_SIGN])),
                    "extensor": muscle(plant.extensor, int(plant.packed[L.EXTENSOR + L.PATH_SIGN]))},
        "thelen": {"max_contraction_velocity": m.max_contraction_velocity,
                   "activation_time_constant": m.activation_time_constant,
                   "deactivation_time_constant": m.deactivation_time_constant,
                   "minimum_activation": m.minimum_activation,
                   "FmaxTendonStrain": m.tendon_strain_at_max_force, "FmaxMuscleStrain": m.passive_strain_at_max_force,
                   "KshapeActive": m.active_shape, "KshapePassive": m.passive_shape,
                   "Af": m.force_velocity_shape, "Flen": m.max_lengthening_force,
                   "fv_linear_extrap_threshold": L.FV_EXTRAP},
        "excitation": {"kind": "fourier", "frequency": excitation.frequency, "flexor": excitation.flexor.tolist(),
                       "extensor": excitation.extensor.tolist(),
                       **({"clamp": [m.minimum_activation, 1.0]} if clamp else {})},
        "start": {"theta": start.theta, "omega": start.omega, "activation": start.activation.tolist(),
                  "fiber_length": start.fiber_length.tolist()},
        "t_end": t_end, "accuracy": accuracy, "path": path, "integrator": "RungeKuttaMerson",
        "repeats": repeats, "dt_out": 1e-3, "check_angles": list(CHECK_ANGLES),
    }


def run_opensim(request: dict) -> dict:
    """The child's answer to one request (a fresh process each time)."""
    done = subprocess.run([sys.executable, str(CHILD)], input=json.dumps(request), capture_output=True, text=True,
                          timeout=900)
    if done.returncode != 0:
        raise RuntimeError(f"{CHILD.name} failed ({done.returncode}): {done.stderr[-3000:]}")
    return json.loads(done.stdout)


def path_error(plant: Plant, check: list[list[float]]) -> tuple[float, float]:
    """Largest |l - l_MT0 - sign r theta| (m) and |r_OpenSim - (-sign r)| (m) over OpenSim's path check rows."""
    dl = dr = 0.0
    for row in check:
        theta = row[0]
        for k, base, spec in ((1, L.FLEXOR, plant.flexor), (3, L.EXTENSOR, plant.extensor)):
            sign = plant.packed[base + L.PATH_SIGN]
            dl = max(dl, abs(row[k] - (spec.musculotendon_length_at_zero + sign * spec.moment_arm * theta)))
            dr = max(dr, abs(row[k + 1] + sign * spec.moment_arm))
    return dl, dr


def hermite(t: np.ndarray, theta: np.ndarray, omega: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Cubic Hermite interpolation of theta (rad) with its rate omega (rad/s) from samples at t (s) to times ``at``."""
    i = np.clip(np.searchsorted(t, at, side="right") - 1, 0, len(t) - 2)
    h = t[i + 1] - t[i]
    s = (at - t[i]) / h
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * theta[i] + (s3 - 2 * s2 + s) * h * omega[i] + (3 * s2 - 2 * s3) * theta[i + 1]
            + (s3 - s2) * h * omega[i + 1])


@njit(cache=False, error_model="numpy")
def _derivative_calls(p, states, u):
    """derivatives() four times per step (the RK4 stages' count) at the recorded step states; returns a checksum."""
    acc = 0.0
    for k in range(states.shape[0] - 1):
        for j in range(4):
            m = 2 * k + (j + 1) // 2
            d = derivatives(states[k, 0] + 1e-12 * j, states[k, 1], states[k, 2], states[k, 3], states[k, 4],
                            states[k, 5], u[m, 0], u[m, 1], p)
            acc += d[1] + d[4] + d[5]
    return acc


#: finger_tap functions whose own time (cProfile tottime) the profile names: label -> function names
PROFILE_PARTS = {"the compiled RK4 kernel (_integrate)": ("_integrate",),
                 "muscle outputs (_muscle_outputs)": ("_muscle_outputs",),
                 "excitation series on the stage grid (Excitation.evaluate)": ("_basis", "evaluate", "fourier_basis",
                                                                               "paper_to_linear", "linear"),
                 "reference angle (Task.desired_angle)": ("desired_angle",)}


def finger_tap_profile(plant: Plant, task: Task, excitation: Excitation, start: State, t_end: float) -> dict:
    """finger_tap's ``Task.simulate`` run: median wall (s), cProfile split (s per run), kernel and derivatives() s."""
    def run() -> None:
        task.simulate(plant, excitation, start, t_end)

    run()  # warm-up: numba's compile (or cache load) is not timed
    walls = _wall_seconds(run, FINGER_TAP_REPEATS)
    profiler = cProfile.Profile()
    profiler.enable()
    for _ in range(FINGER_TAP_REPEATS):
        run()
    profiler.disable()
    own: dict[str, float] = {}
    for (_, _, function), (_, _, tottime, _, _) in pstats.Stats(profiler).stats.items():  # type: ignore[attr-defined]
        own[function] = own.get(function, 0.0) + tottime / FINGER_TAP_REPEATS
    profiled = sum(own.values())
    parts = {label: sum(own.get(f, 0.0) for f in functions) for label, functions in PROFILE_PARTS.items()}
    parts["Python and the rest (Trajectory, checks, allocation)"] = profiled - sum(parts.values())

    # the kernel against its derivatives() calls alone, alternately so that both see the same load
    grid = TimeGrid.make(t_end, plant.simulation.time_step)
    p = plant.packed
    u = excitation.evaluate(grid.stage_times)
    theta_ref = task.desired_angle(grid.stage_times[::2])
    states = np.empty((grid.n_steps + 1, 6))
    _integrate(p, u, grid.step, start.array, theta_ref, task.amplitude, states, 1)
    _derivative_calls(p, states, u)  # compile, untimed
    kernel, rhs = [], []
    for _ in range(FINGER_TAP_REPEATS):
        kernel += _wall_seconds(lambda: _integrate(p, u, grid.step, start.array, theta_ref, task.amplitude, states, 1),
                                1)
        rhs += _wall_seconds(lambda: _derivative_calls(p, states, u), 1)
    costs_only = _wall_seconds(lambda: _integrate(p, u, grid.step, start.array, theta_ref, task.amplitude,
                                                  np.empty((0, 6)), 1), FINGER_TAP_REPEATS)
    sampled = task.simulate(plant, excitation, start, t_end, dt_out=1e-3)
    return {"total": statistics.median(walls), "least": min(walls), "profiled": profiled, "parts": parts,
            "kernel": min(kernel), "rhs": min(rhs),
            "rhs_share": statistics.median(r / k for r, k in zip(rhs, kernel, strict=True)),
            "costs_only": statistics.median(costs_only), "n_steps": grid.n_steps, "step": grid.step,
            "t": sampled.t, "theta": sampled.theta, "min_u": float(sampled.excitation[:, 0].min()),
            "min_activation": float(sampled.activation.min()), "max_activation": float(sampled.activation.max())}


def _theta_error(answer: dict, reference: dict) -> float:
    """Largest |theta - theta_ref| (rad) of a timed OpenSim run at its own step times, the reference interpolated."""
    ref = [np.asarray(reference[k]) for k in ("t", "theta", "omega")]
    return float(np.max(np.abs(np.asarray(answer["step_theta"]) - hermite(*ref, np.asarray(answer["step_t"])))))


def _rms_max_deg(a: np.ndarray, b: np.ndarray) -> str:
    d = np.degrees(a - b)
    return f"RMS {math.sqrt(float(np.mean(d ** 2))):.2e} deg, max {float(np.max(np.abs(d))):.2e} deg"


def main() -> None:
    if importlib.util.find_spec("opensim") is None:
        print("opensim is not installed (pip install opensim==4.6, requirements-dev.txt): nothing to compare")
        return
    plant = default_plant()
    excitation = load_coefficients(COEFFICIENTS)
    task = default_task().matching(excitation)
    start = task.start_state(plant, excitation)
    print(f"finger: default plant, {excitation.frequency:g} Hz optimum ({COEFFICIENTS.relative_to(ROOT)}), task start "
          f"{start}, {T_END:g} s simulated ({T_END * excitation.frequency:g} cycles); load {_load()}")

    def opensim(accuracy: float, path: str = "function", clamp: bool = True, repeats: int = OPENSIM_REPEATS) -> dict:
        return run_opensim(opensim_request(plant, excitation, start, T_END, accuracy, path, repeats, clamp))

    same = {a: opensim(a) for a in ACCURACIES}
    reference = opensim(REFERENCE_ACCURACY, repeats=1)
    wrap = opensim(ACCURACIES[0], path="wrap")
    raw = opensim(ACCURACIES[0], clamp=False)
    raw_reference = opensim(REFERENCE_ACCURACY, clamp=False, repeats=1)
    print(f"OpenSim {reference['opensim']}; excitations as the Fourier series (ExpressionBasedFunction), clamped "
          f"to [a_min, 1] = [{plant.muscle.minimum_activation:g}, 1] before the muscle as finger_tap clamps them "
          "(see the semantics line)")
    for name, answer in (("FunctionBasedPath (LinearFunction of theta)", reference),
                         ("GeometryPath over a WrapCylinder of radius r", wrap)):
        dl, dr = path_error(plant, answer["path_check"])
        print(f"  path {name}: at theta = {', '.join(f'{a:g}' for a in CHECK_ANGLES)} rad, "
              f"max |l_MT - (l_MT0 -/+ r theta)| = {dl:.1e} m, max |moment arm -/+ r| = {dr:.1e} m "
              f"(flexor +{plant.flexor.moment_arm:g} m, extensor -{plant.extensor.moment_arm:g} m)")

    ft = finger_tap_profile(plant, task, excitation, start, T_END)
    ref_t, ref_theta = np.asarray(reference["t"]), np.asarray(reference["theta"])
    print(f"finger_tap fixed-step RK4, h = {ft['step'] * 1e3:g} ms ({ft['n_steps']} steps), Task.simulate (full "
          f"trajectory), median of {FINGER_TAP_REPEATS} after a warm-up: {ft['total'] * 1e3:.3f} ms per run = "
          f"{ft['total'] / T_END * 1e3:.3f} ms per simulated second (least {ft['least'] / T_END * 1e3:.3f}; costs "
          "only, the optimizer's kernel: "
          f"{ft['costs_only'] / T_END * 1e3:.3f} ms/s); theta error against OpenSim at accuracy "
          f"{REFERENCE_ACCURACY:g}: max {float(np.max(np.abs(ft['theta'] - ref_theta))):.2e} rad")
    print(f"OpenSim Manager.integrate, {reference['integrator']} (median and least of {OPENSIM_REPEATS}, fresh Manager "
          "each, nothing recorded):")
    rows = [(f"accuracy {a:g}", same[a], reference) for a in ACCURACIES]
    rows += [(f"accuracy {ACCURACIES[0]:g}, wrap path", wrap, reference),
             (f"accuracy {ACCURACIES[0]:g}, excitation unclamped (OpenSim's own semantics)", raw, raw_reference)]
    ratios = []
    for label, answer, ref in rows:
        wall = statistics.median(answer["wall_seconds"])
        ratios.append((label, wall / ft["total"], min(answer["wall_seconds"]) / ft["least"]))
        print(f"  {label}: {wall * 1e3:.1f} ms per run = {wall / T_END * 1e3:.1f} ms per simulated second (least "
              f"{min(answer['wall_seconds']) / T_END * 1e3:.1f}); "
              f"{answer['steps']} steps ({answer['smallest_step'] * 1e3:.3f} to {answer['largest_step'] * 1e3:.3f} "
              f"ms, {wall / answer['steps'] * 1e6:.0f} us each); theta error against accuracy "
              f"{REFERENCE_ACCURACY:g}: max {_theta_error(answer, ref):.2e} rad")
    print(f"  reference, accuracy {REFERENCE_ACCURACY:g}: "
          f"{statistics.median(reference['wall_seconds']) / T_END * 1e3:.1f} ms per simulated second, "
          f"{reference['steps']} steps; its theta every 1 ms comes from integrating to each sample in turn")
    print(f"ratio OpenSim / finger_tap, wall per simulated second, medians (least) (target {TARGET_RATIO:g}x): "
          + "; ".join(f"{label} {r:.0f}x ({least:.0f}x)" for label, r, least in ratios))

    span = ref_t <= task.duration + 1e-12
    print(f"agreement, finger_tap vs OpenSim at accuracy {REFERENCE_ACCURACY:g}, theta every 1 ms (theta range "
          f"{np.degrees(ref_theta.min()):.1f} to {np.degrees(ref_theta.max()):.1f} deg): over {T_END:g} s "
          f"{_rms_max_deg(ft['theta'], ref_theta)}; over the task's {task.cycles} cycles ({task.duration:g} s) "
          f"{_rms_max_deg(ft['theta'][span], ref_theta[span])}")
    raw_theta = np.asarray(raw_reference["theta"])
    print(f"  against OpenSim with the excitation unclamped: over {T_END:g} s {_rms_max_deg(ft['theta'], raw_theta)}; "
          f"over the task's {task.cycles} cycles {_rms_max_deg(ft['theta'][span], raw_theta[span])}")

    n = ft["n_steps"]
    print(f"profile of finger_tap's Task.simulate (cProfile own time, {ft['profiled'] * 1e3:.3f} ms per run): "
          + "; ".join(f"{label} {sec * 1e3:.3f} ms ({sec / ft['profiled']:.0%})" for label, sec in ft["parts"].items()))
    print(f"  inside the kernel (least of {FINGER_TAP_REPEATS}: {ft['kernel'] * 1e3:.3f} ms, "
          f"{ft['kernel'] / n * 1e9:.0f} ns per RK4 step): 4 derivatives() calls {ft['rhs'] / n * 1e9:.0f} ns per "
          f"step = {ft['rhs'] / (4 * n) * 1e9:.0f} ns each ({ft['rhs_share']:.0%} of the kernel, median of paired "
          "runs: the Thelen curves of two muscles, up to 3 exp each); the RK4 combination, the substep check and the "
          f"J1/J2 sums {(ft['kernel'] - ft['rhs']) / n * 1e9:.0f} ns per step")
    print(f"semantics: OpenSim 4.6's Thelen2003Muscle puts the excitation into da/dt = (u - a)/tau unclamped and "
          f"clamps only the activation to [{plant.muscle.minimum_activation:g}, 1], where finger_tap clamps u to "
          f"[a_min, 1] too (MODEL.md says OpenSim does): this run's flexor u goes down to {ft['min_u']:.1e} < a_min, "
          "which alone moves theta by the 'unclamped' figures above. Otherwise the same: zero pennation (OpenSim's "
          "fixed-width model keeps it 0), no fibre damping in either (Thelen2003Muscle has none), activation "
          f"within [{ft['min_activation']:.3f}, {ft['max_activation']:.3f}] (the floor is not reached), OpenSim's "
          "minimum fibre length not reached, no joint limit in either; OpenSim controls every state's error "
          "adaptively where finger_tap takes fixed steps")

if __name__ == "__main__":
    main()
