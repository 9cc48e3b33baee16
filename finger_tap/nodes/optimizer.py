"""``optimizer``: solves the optimal control problem and publishes the coefficients; live tracking cost.

Parameters ``frequency`` (Hz), ``amplitude`` (rad) and ``effort_weight`` (mu) default to the
model's ``task.*`` values. On start (``solve_on_start``) and whenever one of them is set
(``ros2 param set /optimizer frequency 5.0``) a solve runs in a worker thread, so the executor
keeps spinning; a newer request cancels the running one (``finger_tap.optim.Cancelled``). A
value the task rejects is refused by the parameter service with the reason, and the running
plan goes on. With ``periodic`` (the default) the solve is the steady cycle's (coefficients and
the cycle's start state, :func:`~finger_tap.optim.periodic.optimize_periodic`), so the motion
the nodes play for minutes is the one the solve scored; without it, the paper's 3-cycle problem.
The result is published on the latched ``excitation_coefficients`` (with the start state, when
periodic) and written to ``output_file`` (default: a new file in this node's run directory under
``$ROS_HOME``).

From ``joint_states``, ``desired_joint_states`` and ``muscle_states`` it publishes
``tracking_cost`` (J1, J2, J) over the last ``cost_cycles`` cycles of the set the generator
plays (from ``excitation_schedule``), at ``cost_rate`` Hz of wall time; it takes those streams
itself on that timer (:class:`~finger_tap.ros.polling.PolledCallbackGroup`), best effort.

With ``closed_loop`` the node also re-plans on the live finger (:mod:`finger_tap.loop.closed_loop`):
``replan_lead`` s before every ``replan_every``-th period boundary of the playing set it predicts
the state at that boundary from the latest ``joint_states`` and ``muscle_states``, re-plans the
coefficients from it (:func:`~finger_tap.optim.replan.replan`, warm from the playing set, over
the ``replan_every`` periods it will play, by a deadline that leaves ``replan_margin`` s before the boundary)
and publishes them, naming that boundary, for the generator to switch there (with the playing set's
start state, the cycle's: where a motion restarted with the plan, after ``~/reset`` or by a
simulator that joins late, starts from; theta_d(0) with rested muscles, 40 deg RMS off the
6 Hz cycle, was no place to restart it); a plan that would
arrive late is dropped and counted here, and one that does arrive late is dropped and counted by the
generator. Each re-plan's wall time and predicted cost go out on ``replan_stats``. It is made for
paced runs (simulation time about wall time): in lockstep the generator sends a whole window
ahead and every plan would be late.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from pathlib import Path

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from finger_tap import contract
from finger_tap.errors import InputError
from finger_tap.loop.closed_loop import NS, Observation, Scheduler, Target, load_kernels
from finger_tap.loop.live_cost import LiveCost
from finger_tap.loop.playback import Playback
from finger_tap.model import Plant, save_coefficients
from finger_tap.nodes.common import FingerTapNode, main_for
from finger_tap.nodes.recorder_link import RecorderLink
from finger_tap.optim import Cancelled, SolveSettings, optimize
from finger_tap.optim.cycle import CycleError
from finger_tap.optim.periodic import PeriodicSettings, optimize_periodic
from finger_tap.optim.replan import ReplanSettings, replan
from finger_tap.optim.task import Task, check_reachable
from finger_tap.ros.messages import (
    JointStream,
    MessageError,
    MuscleStream,
    StampOrder,
    coefficients_message,
    cost_message,
    decode_schedule,
    replan_message,
)
from finger_tap.ros.polling import PolledCallbackGroup, take_waiting
from finger_tap.ros.qos import MONITOR, offered

#: A re-plan is sent only if, played for its horizon and this many periods more from the predicted state, it costs
#: less than the playing set (one-period plans judged on their own horizon drove the finger to 59 deg RMS).
JUDGED_PERIODS = 2
#: The closed loop's re-plan budget besides its deadline: short rounds, so a round ends near the deadline (measured
#: at load 9 from a 2 rad/s disturbance at 6 Hz: p50 186 ms and J 0.047 -> 0.011 with these, 717 ms and no gain
#: with ReplanSettings(), docs/STEADY_STATE.md).
REPLAN = ReplanSettings(iterations=8, rounds=2)
#: Settable task fields of this node, with the range a solve accepts (tapping frequencies; rad; mu).
TASK_PARAMETERS = {"frequency": (0.5, 20.0, "Hz"), "amplitude": (0.01, 1.5, "rad"), "effort_weight": (0.0, 1.0, "")}


def run_directory(start: float | None = None) -> Path:
    """This node's run directory: ``$ROS_HOME/finger_tap/optimizer/<start time>`` (ROS_HOME default ~/.ros)."""
    home = Path(os.environ.get("ROS_HOME") or Path.home() / ".ros")
    return home / "finger_tap" / "optimizer" / time.strftime("%Y%m%d-%H%M%S", time.localtime(start))


class Optimizer(FingerTapNode):
    """Re-solves on parameter changes in a worker thread; publishes coefficients and the live cost."""

    def __init__(self, **kwargs: object):
        super().__init__("optimizer", **kwargs)
        self.plant_: Plant = self.plant()
        self.base_task: Task = self.task()
        for name, (low, high, unit) in TASK_PARAMETERS.items():
            self.declare(name, float(getattr(self.base_task, name)), f"task override of task.{name}, settable",
                         read_only=False, unit=unit, low=low, high=high)
        self.quick = self.declare("quick", False, "use SolveSettings.quick() (smoke runs, tests)")
        output = self.declare("output_file", "", "coefficient YAML written after each solve (replaced by the next); "
                              "'' writes each solve to a new file in the run directory under $ROS_HOME")
        self.cost_cycles = self.declare("cost_cycles", 3, "cycles of the live tracking_cost window", low=1,
                                        high=1000)
        cost_rate = self.declare_rate("cost_rate", 10.0, "tracking_cost messages per wall s")
        solve_on_start = self.declare("solve_on_start", True, "solve once at start")
        self.periodic = self.declare("periodic", True, "solve for the steady cycle (optimize --periodic: the "
                                     "coefficients and the cycle's start state, which the generator announces and "
                                     "the simulator starts from); false: the paper's 3 cycles from theta_d(0), whose "
                                     "plan, played on, drifts to another cycle")
        self.closed_loop = self.declare("closed_loop", False, "re-plan from the live state ahead of period "
                                        "boundaries (paced runs); false: open loop, the set plays as it is")
        every = self.declare("replan_every", 3, "closed loop: re-plan for every this many period boundaries, over "
                             "as many periods (one-period plans are no better than the set over the periods after "
                             "them)", low=1, high=100)
        lead = self.declare("replan_lead", 0.45, "closed loop: start a re-plan this long before its boundary (about "
                            "0.9 replan_every periods)", unit="s", low=0.01, high=10.0)
        margin = self.declare("replan_margin", 0.01, "closed loop: a plan published later than this before its "
                              "boundary is late (dropped)", unit="s", low=0.0, high=1.0)
        self.recorder = RecorderLink(self, "tracking_cost is published once it subscribes to it")
        self.parameters_done()
        if margin >= lead:
            raise InputError(f"node 'optimizer': 'replan_margin' ({margin:g} s) must be below 'replan_lead' "
                             f"({lead:g} s)")
        self.output_file = Path(output) if output else None
        self.run_dir = run_directory()
        self.task_ = self._requested({})

        self._lock = threading.Lock()
        self._cancel = threading.Event()
        self.coefficients_pub = self.create_publisher(Float64MultiArray, contract.EXCITATION_COEFFICIENTS.name,
                                                      offered(contract.EXCITATION_COEFFICIENTS))
        self.cost_pub = self.create_publisher(Float64MultiArray, contract.TRACKING_COST.name,
                                              offered(contract.TRACKING_COST))
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._changed)

        self.live = LiveCost()
        self.playing: Task | None = None  #: the task of the set the generator plays
        self.playback: Playback | None = None  #: the schedule entry in force
        self._joint_now: tuple[int, float, float] | None = None  #: the latest joint_states (stamp, theta, omega)
        self._muscle_now: np.ndarray | None = None  #: the latest muscle_states (2, 5)
        self.scheduler = Scheduler(self.plant_, every=every, lead_ns=round(lead * NS), margin_ns=round(margin * NS))
        self._replanning = False
        self.replan_pub = self.create_publisher(Float64MultiArray, contract.REPLAN_STATS.name,
                                                offered(contract.REPLAN_STATS))
        self._order = {"joint_states": StampOrder(), "desired_joint_states": StampOrder()}
        polled = PolledCallbackGroup()
        self._joints, self._muscles = JointStream(), MuscleStream()
        self.streams = [
            self.create_subscription(JointState, contract.JOINT_STATES.name, self._add_joint, MONITOR,
                                     callback_group=polled, raw=True),
            self.create_subscription(JointState, contract.DESIRED_JOINT_STATES.name, self._add_desired, MONITOR,
                                     callback_group=polled, raw=True),
            self.create_subscription(Float64MultiArray, contract.MUSCLE_STATES.name, self._add_muscle, MONITOR,
                                     callback_group=polled, raw=True),
        ]
        self.create_subscription(Float64MultiArray, contract.EXCITATION_SCHEDULE.name, self._on_schedule,
                                 offered(contract.EXCITATION_SCHEDULE))
        # wall time: in lockstep, simulated time runs many times faster than anyone reads the cost
        self.create_timer(1.0 / cost_rate, self.publish_cost, clock=Clock(clock_type=ClockType.STEADY_TIME))
        if solve_on_start and not self.closed_loop:
            self.request_solve()
        if self.closed_loop:
            seconds = load_kernels(self.plant_, self.task_)  # before the first deadline, not inside it
            self.get_logger().info(f"closed loop: re-plan kernels loaded in {seconds:.1f} s")
            self.create_timer(0.005, self.closed_loop_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))

    # -- solving ---------------------------------------------------------------------------------

    def _requested(self, changes: dict[str, float]) -> Task:
        """The task with this node's overrides (``changes`` first), validated with the plant."""
        values = {name: float(changes.get(name, self.get_parameter(name).value)) for name in TASK_PARAMETERS}
        task = self.base_task.replace(**values)
        check_reachable(self.plant_, task, f"node '{self.get_name()}'")
        return task

    def _validate(self, parameters: list[Parameter]) -> SetParametersResult:
        """Reject a task change the task would reject, with its reason; the running plan then goes on."""
        changes = {p.name: p.value for p in parameters if p.name in TASK_PARAMETERS}
        try:
            for name, value in changes.items():
                low, high, unit = TASK_PARAMETERS[name]
                if isinstance(value, bool) or not isinstance(value, (int, float)) or not low <= value <= high:
                    raise InputError(f"'{name}' must be a number in [{low:g}, {high:g}] {unit}".rstrip()
                                     + f", got {value!r}")
            self._requested(changes)
        except InputError as exc:
            self.get_logger().warning(f"refused: {exc}; the running plan goes on")
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _changed(self, parameters: list[Parameter]) -> None:
        if any(p.name in TASK_PARAMETERS for p in parameters):
            self.request_solve()

    def request_solve(self) -> None:
        """Start a solve for the current task parameters, cancelling one still running."""
        with self._lock:
            self._cancel.set()
            self._cancel = cancel = threading.Event()
            self.task_ = task = self._requested({})
            threading.Thread(target=self._solve, args=(task, cancel), daemon=True,
                             name=f"solve {task.frequency:g} Hz").start()
        self.get_logger().info(f"solving for {task.frequency:g} Hz, A = {task.amplitude:g} rad, "
                               f"mu = {task.effort_weight:g}")

    def _solve(self, task: Task, cancel: threading.Event) -> None:
        """Worker thread: one solve; publish and write unless superseded."""
        progress = self.get_logger().info
        try:
            if self.periodic:
                solution = optimize_periodic(self.plant_, task, settings=PeriodicSettings.quick() if self.quick
                                             else None, cancel=cancel, progress=progress)
            else:
                solution = optimize(self.plant_, task, settings=SolveSettings.quick() if self.quick else None,
                                    cancel=cancel, progress=progress)
        except Cancelled:
            solution = None
        except CycleError as exc:
            self.get_logger().error(f"no steady cycle at {task.frequency:g} Hz ({exc}): the running plan goes on")
            return
        start = solution.start if self.periodic and solution is not None else None
        with self._lock:
            if solution is None or cancel.is_set():
                self.get_logger().info(f"solve for {task.frequency:g} Hz superseded")
                return
            self.coefficients_pub.publish(coefficients_message(solution.excitation, start))
            path = self._output_path(task)
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                save_coefficients(path, solution.excitation, solution.metrics(), start)
                where = f", written to {path}"
            except OSError as exc:
                where = f"; could not write {path}: {exc.strerror}"
        self.get_logger().info(f"published {task.frequency:g} Hz {'periodic' if start else '3-cycle'} coefficients: "
                               f"J = {solution.J:.6g} "
                               f"(J1 {solution.J1:.4g}, J2 {solution.J2:.4g}) in {solution.solve_seconds:.1f} s"
                               + where)

    def _output_path(self, task: Task) -> Path:
        """``output_file``, or a file of this solve's own in the run directory (never one already there)."""
        if self.output_file is not None:
            return self.output_file
        path = self.run_dir / f"coefficients_{task.frequency:g}Hz.yaml"
        k = 2
        while path.exists():
            path = self.run_dir / f"coefficients_{task.frequency:g}Hz_{k}.yaml"
            k += 1
        return path

    # -- live cost -------------------------------------------------------------------------------

    def _on_schedule(self, msg: Float64MultiArray) -> None:
        try:
            playback = decode_schedule(msg)
        except MessageError as exc:
            self.rejections.reject(contract.EXCITATION_SCHEDULE.name, exc)
            return
        self.playing = self.base_task.matching(playback.excitation)
        self.playback = playback

    def _joint_state(self, topic: str, msg: bytes) -> tuple[int, float, float] | None:
        try:
            stamp, position, velocity = self._joints.decode(msg)
            self._order[topic].check(stamp)
        except MessageError as exc:
            self.rejections.reject(topic, exc)
            return None
        return stamp, position, velocity

    def _add_joint(self, msg: bytes, info: dict | None = None) -> None:
        if (sample := self._joint_state("joint_states", msg)) is not None:
            self.live.joint.append(*sample[:2])
            self._joint_now = sample

    def _add_desired(self, msg: bytes, info: dict | None = None) -> None:
        if (sample := self._joint_state("desired_joint_states", msg)) is not None:
            self.live.desired.append(*sample[:2])

    def _add_muscle(self, msg: bytes, info: dict | None = None) -> None:
        try:
            muscles = self._muscles.decode(msg)
        except MessageError as exc:
            self.rejections.reject("muscle_states", exc)
            return
        activation = muscles[:, 1]
        self.live.activation_square.append(float(activation @ activation))
        self._muscle_now = muscles

    def publish_cost(self) -> None:
        """Timer: take the samples that came since the last tick; publish ``tracking_cost`` once a window is full
        and a recorder asked for (``wait_for_recorder``) subscribes to it (a lockstep motion fills its first window
        within a wall second, before discovery may have matched the recorder: its first costs were not recorded)."""
        for subscription in self.streams:
            take_waiting(subscription, subscription.callback)
        cost = self.live.cost(self.playing or self.task_, self.cost_cycles)
        if cost is not None and self.recorder.listens(self.cost_pub):
            self.cost_pub.publish(cost_message(*cost))

    # -- closed loop ----------------------------------------------------------------------------

    def closed_loop_tick(self) -> None:
        """Timer: take the latest state; start the re-plan of the coming boundary when it is due (one at a time)."""
        for subscription in self.streams:
            take_waiting(subscription, subscription.callback)
        playback, joint, muscle = self.playback, self._joint_now, self._muscle_now
        if self._replanning or playback is None or joint is None or muscle is None:
            return
        target = self.scheduler.target(playback, self._sim_now())
        if target is None:
            return
        state = np.array([joint[1], joint[2], muscle[0, 1], muscle[1, 1], muscle[0, 2], muscle[1, 2]])
        self._replanning = True
        threading.Thread(target=self._replan, args=(playback, Observation(joint[0], state), target), daemon=True,
                         name="replan").start()

    def _sim_now(self) -> int:
        """Simulation time now, ns: this node's /clock, or the latest joint_states stamp when that is ahead (a busy
        executor takes /clock late; the simulator's stamps are the motion's own time)."""
        joint = self._joint_now
        return max(self.get_clock().now().nanoseconds, joint[0] if joint is not None else 0)

    def _replan(self, playback: Playback, observation: Observation, target: Target) -> None:
        """Worker thread: predict the boundary's state, re-plan by the deadline, publish if in time."""
        try:
            task = self.base_task.matching(playback.excitation)
            start = self.scheduler.predict(playback, observation, target)
            left = (target.first_sample_ns - self._sim_now() - self.scheduler.margin_ns) * 1e-9
            if left <= 0.0:
                self.scheduler.in_time(target, target.first_sample_ns)  # counted as dropped
                return
            horizon = self.scheduler.every * task.period
            plan = replan(self.plant_, task, playback.excitation, start, left, start_time=target.phase,
                          horizon=horizon, settings=REPLAN, judge_horizon=horizon + JUDGED_PERIODS * task.period)
            if plan.kept_previous:  # no better than the playing set over the periods after it: nothing to switch
                self.scheduler.counts["kept"] += 1
            elif self.scheduler.in_time(target, self._sim_now()):
                self.coefficients_pub.publish(coefficients_message(plan.excitation, playback.start, target.boundary_ns))
            counts = self.scheduler.counts
            self.replan_pub.publish(replan_message(plan.seconds, plan.J, plan.previous_cost,
                                                   target.boundary_ns * 1e-9, counts["published"],
                                                   counts["dropped_late"], counts["kept"]))
        except (InputError, ValueError) as exc:  # an observation off the grid, a state the model rejects
            self.get_logger().warning(f"re-plan for t = {target.boundary_ns * 1e-9:.3f} s skipped: {exc}",
                                      throttle_duration_sec=5.0)
        finally:
            self._replanning = False

    def close(self) -> None:
        """Cancel a running solve, then log the rejected-message count."""
        self._cancel.set()
        if self.closed_loop:
            c = self.scheduler.counts
            self.get_logger().info(f"closed loop: {c['started']} re-plans started, {c['published']} published, "
                                   f"{c['dropped_late']} dropped late, {c['kept']} no better than the playing set "
                                   f"over {JUDGED_PERIODS} more periods (not sent)")
        super().close()


def main(args: list[str] | None = None) -> int:
    """Console script ``optimizer``."""
    return main_for(Optimizer, args)


if __name__ == "__main__":
    sys.exit(main())
