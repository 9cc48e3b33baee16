"""The finger_tap finger as an OpenSim 4.6 model, forward-simulated by OpenSim's Manager: the speed reference.

Run as a child process (``python benchmarks/opensim_finger.py < request.json``) by
:mod:`benchmarks.bench_opensim`: OpenSim's Moco bundles its own libcasadi, which cannot share a
process with the casadi wheel finger_tap.optim loads. Imports nothing of finger_tap (only opensim,
json, math, sys, time). Reads one JSON request on stdin, writes one JSON answer on stdout.

The model: one body ("finger", mass m, centre of mass at d on the body's x axis, moment of inertia
I about the joint, so I - m d^2 about the centre of mass) on a PinJoint about z at the ground origin;
gravity is +y, so with theta = 0 horizontal gravity flexes the finger (torque m g d cos(theta), as
finger_tap's). Optional joint stiffness and damping as a SpringGeneralizedForce (finger_tap has none).
Two Thelen2003Muscle actuators (zero pennation at optimum) with a path of constant moment arm r:

- ``"path": "function"`` (default): a FunctionBasedPath whose length is the LinearFunction
  l_MT(theta) = l_MT0 + sign r theta of the joint coordinate (sign -1 flexor, +1 extensor), exactly
  finger_tap's ``musculotendon_length``; OpenSim applies the tension as the generalized force
  -dl_MT/dtheta F = -sign r F.
- ``"path": "wrap"``: a two-point GeometryPath (origin on ground, insertion on the finger) over a
  WrapCylinder of radius r centred on the joint axis: tangent, arc, tangent, whose tangent lengths
  do not change as the finger turns, so the length is l_MT0 + sign r theta while the path stays
  wrapped (the geometry below keeps it wrapped for |theta| < about 1 rad).

Excitations reach the muscles through a PrescribedController: ``"kind": "fourier"`` as an
ExpressionBasedFunction of time (the paper-form series itself, evaluated exactly), ``"kind":
"table"`` as a PiecewiseLinearFunction of samples at a fixed step. OpenSim 4.6's Thelen2003Muscle
uses the excitation unclamped in its activation dynamics (only the activation is clamped to
[minimum_activation, 1]); ``"clamp": [lo, hi]`` clamps the excitation before it reaches the muscle
(the series as min(hi, max(lo, series)); table samples one by one), as finger_tap clamps it to
[a_min, 1].

Request (SI units)::

    {"body": {"mass": kg, "inertia": kg m^2 about the joint, "com_distance": m, "gravity": m/s^2},
     "joint": {"stiffness": N m/rad, "damping": N m s/rad},          (optional, default 0)
     "muscles": {"flexor" | "extensor": {"max_isometric_force": N, "optimal_fiber_length": m,
                 "tendon_slack_length": m, "pennation_angle_at_optimal": rad, "moment_arm": m,
                 "path_sign": -1 | +1, "musculotendon_length_at_zero": m}},
     "thelen": {"max_contraction_velocity": L_opt/s, "activation_time_constant": s,
                "deactivation_time_constant": s, "minimum_activation", "FmaxTendonStrain",
                "FmaxMuscleStrain", "KshapeActive", "KshapePassive", "Af", "Flen",
                "fv_linear_extrap_threshold"},
     "excitation": {"kind": "fourier", "frequency": Hz, "flexor": [A0, A1..AK, B1..BK], "extensor": [...]}
                 | {"kind": "table", "step": s, "u_flexor": [...], "u_extensor": [...]}
                 (either with an optional "clamp": [lo, hi]),
     "start": {"theta": rad, "omega": rad/s, "activation": [a_f, a_e], "fiber_length": [m, m]},
     "t_end": s, "accuracy": integrator accuracy, "path": "function" | "wrap",
     "integrator": "RungeKuttaMerson" (default) or another Manager.IntegratorMethod_* name,
     "repeats": timed runs (default 1), "dt_out": s (default 0.001), "check_angles": [rad, ...]}

Answer::

    {"opensim": version, "integrator", "accuracy", "path",
     "wall_seconds": [s of each timed manager.integrate(t_end), time.perf_counter, nothing recorded],
     "final_state": [theta, omega, a_f, a_e, l_f, l_e] of the timed run,
     "steps": integrator steps of the same run integrated again recording every step (OpenSim's Python API
     does not wrap SimTK::Integrator, whose step counters are therefore out of reach), "largest_step",
     "smallest_step": s, "recorded_wall_seconds": s of that run, "recorded_final_state",
     "step_t": [s], "step_theta": [rad] at each of its steps,
     "t": [s] every dt_out, "theta": [rad], "omega": [rad/s] of a third run integrated to each output time in
     turn (Manager.integrate stops exactly there, so its steps are at most dt_out),
     "sampled_wall_seconds": s of that run,
     "path_check": [[theta, l_flexor, r_flexor, l_extensor, r_extensor], ...] (m, OpenSim's own path length and
     computeMomentArm at each check angle)}

The Manager integrates with its defaults but for the method and accuracy (RungeKuttaMerson,
the accuracy applied to every state; no step size limits).
"""

import json
import math
import sys
import time

import opensim as osim

MUSCLES = ("flexor", "extensor")
#: wrap geometry: the insertion's tangent length (m) off the cylinder, and the arc (rad) wrapped at theta = 0
WRAP_INSERTION_TANGENT = 0.005
WRAP_ARC_AT_ZERO = 1.1


def _fourier_expression(frequency: float, paper: list[float]) -> str:
    """u(t) = A0/2 + sum_n A_n cos(2 pi n f t + B_n) as a Lepton expression of x = t (s)."""
    k = (len(paper) - 1) // 2
    terms = [f"{0.5 * paper[0]!r}"]
    for n in range(1, k + 1):
        terms.append(f"{paper[n]!r}*cos({2.0 * math.pi * n * frequency!r}*x+{paper[k + n]!r})")
    return "+".join(terms).replace("+-", "-")


def _excitation_function(excitation: dict, name: str) -> "osim.Function":
    """The excitation of muscle ``name`` as a function of time."""
    clamp = excitation.get("clamp")
    if excitation["kind"] == "fourier":
        expression = _fourier_expression(excitation["frequency"], excitation[name])
        if clamp is not None:
            expression = f"min({float(clamp[1])!r}, max({float(clamp[0])!r}, {expression}))"
        f = osim.ExpressionBasedFunction()
        f.setExpression(expression)
        f.setVariables(osim.StdVectorString(["x"]))
        return f
    table = osim.PiecewiseLinearFunction()
    for i, u in enumerate(excitation[f"u_{name}"]):
        table.addPoint(i * excitation["step"], u if clamp is None else min(clamp[1], max(clamp[0], u)))
    return table


def _function_path(coordinate_path: str, muscle: dict) -> "osim.FunctionBasedPath":
    """Path length l_MT0 + sign r theta as a LinearFunction of the joint coordinate."""
    path = osim.FunctionBasedPath()
    path.setCoordinatePaths(osim.StdVectorString([coordinate_path]))
    path.setLengthFunction(osim.LinearFunction(muscle["path_sign"] * muscle["moment_arm"],
                                               muscle["musculotendon_length_at_zero"]))
    return path


def _wrap_points(muscle: dict) -> tuple[tuple[float, float], tuple[float, float]]:
    """(origin on ground, insertion on the finger at theta = 0), in the joint's xy plane, m.

    The path runs along y = s r (s = +1 flexor, the palmar side, -1 extensor) towards +x, touches
    the cylinder at (0, s r), wraps an arc of WRAP_ARC_AT_ZERO and leaves it along the tangent for
    WRAP_INSERTION_TANGENT to the insertion; the origin's tangent length makes up l_MT0. Turning the
    finger by theta moves the insertion's tangent point along the circle by theta, so the arc (and the
    length) changes by -s r theta, the tangents not at all.
    """
    r = muscle["moment_arm"]
    s = -muscle["path_sign"]
    phi = WRAP_ARC_AT_ZERO
    t_i = WRAP_INSERTION_TANGENT
    t_o = muscle["musculotendon_length_at_zero"] - r * phi - t_i
    if t_o <= 0:
        raise ValueError("musculotendon_length_at_zero too short for the wrap geometry")
    insertion = (r * math.sin(phi) + t_i * math.cos(phi), s * (r * math.cos(phi) - t_i * math.sin(phi)))
    return (-t_o, s * r), insertion


def _model(request: dict):
    """(model, joint coordinate, {name: muscle}) for the request (see the module docstring)."""
    body_spec = request["body"]
    model = osim.Model()
    model.setName("finger_tap_finger")
    model.setGravity(osim.Vec3(0, body_spec["gravity"], 0))  # +y is down: gravity flexes a horizontal finger
    m, d = body_spec["mass"], body_spec["com_distance"]
    i_com = body_spec["inertia"] - m * d * d
    body = osim.Body("finger", m, osim.Vec3(d, 0, 0), osim.Inertia(i_com, i_com, i_com))
    model.addBody(body)
    joint = osim.PinJoint("mcp", model.getGround(), osim.Vec3(0), osim.Vec3(0), body, osim.Vec3(0), osim.Vec3(0))
    model.addJoint(joint)
    coordinate = joint.updCoordinate()
    coordinate.setName("theta")
    coordinate.setRangeMin(-4 * math.pi)
    coordinate.setRangeMax(4 * math.pi)
    joint_spec = request.get("joint", {})
    if joint_spec.get("stiffness", 0.0) or joint_spec.get("damping", 0.0):
        spring = osim.SpringGeneralizedForce("theta")
        spring.setName("joint_spring")
        spring.setStiffness(joint_spec.get("stiffness", 0.0))
        spring.setRestLength(0.0)
        spring.setViscosity(joint_spec.get("damping", 0.0))
        model.addForce(spring)
    kind = request.get("path", "function")
    thelen = request["thelen"]
    muscles = {}
    for name in MUSCLES:
        spec = request["muscles"][name]
        muscle = osim.Thelen2003Muscle(name, spec["max_isometric_force"], spec["optimal_fiber_length"],
                                       spec["tendon_slack_length"], spec.get("pennation_angle_at_optimal", 0.0))
        for key, value in thelen.items():
            getattr(muscle, f"set_{key}")(value)
        if kind == "wrap":
            origin, insertion = _wrap_points(spec)
            muscle.addNewPathPoint(f"{name}_origin", model.getGround(), osim.Vec3(origin[0], origin[1], 0))
            muscle.addNewPathPoint(f"{name}_insertion", body, osim.Vec3(insertion[0], insertion[1], 0))
            # one cylinder per muscle, restricted to the muscle's side (+y flexor, -y extensor): unrestricted,
            # OpenSim wraps the side the straight origin-insertion line passes the axis on, which flips
            # to the other side once the wrapped arc exceeds 90 degrees
            cylinder = osim.WrapCylinder()
            cylinder.setName(f"{name}_cylinder")
            cylinder.set_radius(spec["moment_arm"])
            cylinder.set_length(0.1)
            cylinder.set_quadrant("-y" if spec["path_sign"] > 0 else "+y")
            model.getGround().addWrapObject(cylinder)
            muscle.updGeometryPath().addPathWrap(cylinder)
        elif kind == "function":
            muscle.set_path(_function_path(coordinate.getAbsolutePathString(), spec))
        else:
            raise ValueError(f"unknown path kind {kind!r}")
        model.addForce(muscle)
        muscles[name] = muscle
    controller = osim.PrescribedController()
    controller.setName("excitations")
    for name in MUSCLES:
        controller.addActuator(muscles[name])
        controller.prescribeControlForActuator(name, _excitation_function(request["excitation"], name))
    model.addController(controller)
    model.finalizeConnections()
    return model, coordinate, muscles


def _path_check(model, coordinate, muscles, angles: list[float]) -> list[list[float]]:
    """[theta, l_flexor, r_flexor, l_extensor, r_extensor] at each angle (m), from OpenSim's own path."""
    state = model.initSystem()
    rows = []
    for theta in angles:
        coordinate.setValue(state, theta)
        model.realizeVelocity(state)
        row = [theta]
        for name in MUSCLES:
            row += [muscles[name].getLength(state), muscles[name].computeMomentArm(state, coordinate)]
        rows.append(row)
    return rows


def _start(model, coordinate, muscles, start: dict):
    """The initial state: the given angle, speed, activations and fibre lengths (no equilibration)."""
    state = model.initSystem()
    coordinate.setValue(state, start["theta"])
    coordinate.setSpeedValue(state, start["omega"])
    for i, name in enumerate(MUSCLES):
        muscles[name].setActivation(state, start["activation"][i])
        muscles[name].setFiberLength(state, start["fiber_length"][i])
    state.setTime(0.0)
    return state


def _manager(model, state, request: dict, record: bool = False) -> "osim.Manager":
    """A Manager at the request's integrator and accuracy, from ``state``; ``record``: keep every step's state."""
    manager = osim.Manager(model)
    manager.setIntegratorMethod(getattr(osim.Manager, "IntegratorMethod_" + request.get("integrator",
                                                                                     "RungeKuttaMerson")))
    manager.setIntegratorAccuracy(request["accuracy"])
    manager.setWriteToStorage(record)
    manager.setRecordStatesTrajectory(record)
    manager.setPerformAnalyses(False)
    manager.initialize(state)
    return manager


def _state_vector(model, coordinate, muscles, state) -> list[float]:
    """[theta (rad), omega (rad/s), a_f, a_e, l_f (m), l_e (m)] of an OpenSim state, finger_tap's order."""
    return [coordinate.getValue(state), coordinate.getSpeedValue(state),
            *(muscles[n].getActivation(state) for n in MUSCLES), *(muscles[n].getFiberLength(state) for n in MUSCLES)]


def answer(request: dict) -> dict:
    """Build, verify the path of, and forward-simulate the model of one request (see the module docstring)."""
    model, coordinate, muscles = _model(request)
    check = _path_check(model, coordinate, muscles, request.get("check_angles", [-0.6, -0.31, 0.0, 0.31, 0.6]))
    t_end = float(request["t_end"])

    # the timed runs: one integrate to t_end each, from a fresh Manager
    walls = []
    for _ in range(int(request.get("repeats", 1))):
        manager = _manager(model, _start(model, coordinate, muscles, request["start"]), request)
        begin = time.perf_counter()
        state = manager.integrate(t_end)
        walls.append(time.perf_counter() - begin)
    final = _state_vector(model, coordinate, muscles, state)

    # the same run again, recording the state at every integrator step (OpenSim's Python API does not wrap
    # SimTK::Integrator, so its step counters are out of reach): the steps are the rows after the first
    manager = _manager(model, _start(model, coordinate, muscles, request["start"]), request, record=True)
    begin = time.perf_counter()
    state = manager.integrate(t_end)
    recorded_wall = time.perf_counter() - begin
    table = manager.getStatesTable()
    steps = table.getNumRows() - 1
    step_times = list(table.getIndependentColumn())
    column = table.getDependentColumn(coordinate.getAbsolutePathString() + "/value")
    step_theta = [column[i] for i in range(column.size())]
    recorded_final = _state_vector(model, coordinate, muscles, state)

    # the sampled run: theta at every dt_out
    dt_out = float(request.get("dt_out", 1e-3))
    n = round(t_end / dt_out)
    manager = _manager(model, _start(model, coordinate, muscles, request["start"]), request)
    theta = [request["start"]["theta"]]
    omega = [request["start"]["omega"]]
    begin = time.perf_counter()
    for k in range(1, n + 1):
        state = manager.integrate(k * t_end / n)
        theta.append(coordinate.getValue(state))
        omega.append(coordinate.getSpeedValue(state))
    sampled = time.perf_counter() - begin
    widths = [step_times[i + 1] - step_times[i] for i in range(steps)]
    return {"opensim": osim.GetVersionAndDate(), "integrator": request.get("integrator", "RungeKuttaMerson"),
            "accuracy": request["accuracy"], "path": request.get("path", "function"), "wall_seconds": walls,
            "final_state": final, "steps": steps, "largest_step": max(widths), "smallest_step": min(widths),
            "recorded_wall_seconds": recorded_wall, "recorded_final_state": recorded_final,
            "step_t": step_times, "step_theta": step_theta,
            "t": [k * t_end / n for k in range(n + 1)], "theta": theta, "omega": omega,
            "sampled_wall_seconds": sampled, "path_check": check}


if __name__ == "__main__":
    osim.Logger.removeFileSink()  # no opensim.log in the working directory
    osim.Logger.setLevelString("Warn")
    json.dump(answer(json.load(sys.stdin)), sys.stdout)
