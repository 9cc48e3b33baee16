"""``optimizer``: solves the optimal control problem and publishes the coefficients; live tracking cost.

Parameters ``frequency`` (Hz), ``amplitude`` (rad) and ``effort_weight`` (mu) default to
the model's ``task.*`` values. On start (``solve_on_start``) and whenever one of them is
set (``ros2 param set /optimizer frequency 5.0``) a solve runs in a worker thread, so the
executor keeps spinning; a newer request cancels the running one (``finger_tap.optim.Cancelled``).
The result is written to ``output_file`` and published on the latched ``excitation_coefficients``.

From ``joint_states``, ``desired_joint_states`` and ``muscle_states`` (same order as
``joint_states``) it publishes ``tracking_cost`` (J1, J2, J) over the last ``cost_cycles``
cycles (:class:`~finger_tap.ros.live_cost.LiveCost`) at ``cost_rate`` Hz of wall time. It takes
those streams itself on that timer (:class:`~finger_tap.nodes.common.PolledCallbackGroup`): the
executor does not wake for each of their samples, so a 1 kHz loop (or a lockstep run many
times faster) costs this node little.
"""

from __future__ import annotations

import sys
import threading
from pathlib import Path

from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from finger_tap.errors import InputError
from finger_tap.model.excitation import save_coefficients
from finger_tap.model.parameters import ParameterError, Parameters
from finger_tap.nodes.common import (
    LATCHED_QOS,
    MONITOR_QOS,
    FingerTapNode,
    PolledCallbackGroup,
    main_for,
    take_waiting,
)
from finger_tap.optim import Cancelled, SolveSettings, optimize
from finger_tap.ros.live_cost import LiveCost
from finger_tap.ros.messages import (
    MessageError,
    StampOrder,
    coefficients_message,
    cost_message,
    decode_joint_state,
    decode_muscle_states,
)

#: Task parameters of this node -> the model's dotted names they override.
TASK_PARAMETERS = {"frequency": "task.frequency", "amplitude": "task.amplitude", "effort_weight": "task.effort_weight"}


class Optimizer(FingerTapNode):
    """Re-solves on parameter changes in a worker thread; publishes coefficients and the live cost."""

    def __init__(self, **kwargs: object):
        super().__init__("optimizer", **kwargs)
        for name, dotted in TASK_PARAMETERS.items():
            self.declare(name, self.params.as_dict()[dotted], f"task override of {dotted}", read_only=False)
        self.quick = bool(self.declare("quick", False, "use SolveSettings.quick() (smoke runs, tests)"))
        self.output_file = str(self.declare("output_file", "coefficients.yaml", "coefficient YAML written after "
                                            "each solve; '' writes none"))
        self.cost_cycles = int(self.declare("cost_cycles", 3, "cycles of the live tracking_cost window"))
        cost_rate = float(self.declare("cost_rate", 10.0, "tracking_cost messages per wall s, Hz"))
        solve_on_start = bool(self.declare("solve_on_start", True, "solve once at start"))
        if self.cost_cycles < 1 or not cost_rate > 0.0:
            raise ParameterError("node 'optimizer': 'cost_cycles' must be >= 1 and 'cost_rate' > 0 Hz")
        self.task = self._task_parameters({})

        self._lock = threading.Lock()
        self._cancel = threading.Event()
        self._worker: threading.Thread | None = None
        self.coefficients_pub = self.create_publisher(Float64MultiArray, "excitation_coefficients", LATCHED_QOS)
        self.cost_pub = self.create_publisher(Float64MultiArray, "tracking_cost", 10)
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._changed)

        self.live = LiveCost()
        self._order = {"joint_states": StampOrder(), "desired_joint_states": StampOrder()}
        polled = PolledCallbackGroup()
        self.joint_sub = self.create_subscription(JointState, "joint_states", self._add_joint, MONITOR_QOS,
                                                  callback_group=polled)
        self.desired_sub = self.create_subscription(JointState, "desired_joint_states", self._add_desired,
                                                    MONITOR_QOS, callback_group=polled)
        self.muscle_sub = self.create_subscription(Float64MultiArray, "muscle_states", self._add_muscle, MONITOR_QOS,
                                                   callback_group=polled)
        # wall time: in lockstep, simulated time runs many times faster than anyone reads the cost
        self.create_timer(1.0 / cost_rate, self.publish_cost, clock=Clock(clock_type=ClockType.STEADY_TIME))
        if solve_on_start:
            self.request_solve()

    # -- solving ---------------------------------------------------------------------------------

    def _task_parameters(self, changes: dict[str, float]) -> Parameters:
        """The model parameters with this node's task overrides (``changes`` first), validated."""
        values = {name: changes.get(name, self.get_parameter(name).value) for name in TASK_PARAMETERS}
        return self.params.replace(**{TASK_PARAMETERS[n]: v for n, v in values.items()})

    def _validate(self, parameters: list[Parameter]) -> SetParametersResult:
        """Reject a task change the model would reject, with its reason."""
        changes = {p.name: p.value for p in parameters if p.name in TASK_PARAMETERS}
        try:
            self._task_parameters(changes)
        except InputError as exc:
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
            self.task = params = self._task_parameters({})
            self._worker = threading.Thread(target=self._solve, args=(params, cancel), daemon=True,
                                            name=f"solve {params.task.frequency:g} Hz")
            self._worker.start()
        self.get_logger().info(f"solving for {params.task.frequency:g} Hz, A = {params.task.amplitude:g} rad, "
                               f"mu = {params.task.effort_weight:g}")

    def _solve(self, params: Parameters, cancel: threading.Event) -> None:
        """Worker thread: one solve; publish and write unless superseded."""
        settings = SolveSettings.quick() if self.quick else None
        try:
            solution = optimize(params, settings=settings, cancel=cancel,
                                progress=lambda line: self.get_logger().info(line))
        except Cancelled:
            solution = None
        with self._lock:
            if solution is None or cancel.is_set():
                self.get_logger().info(f"solve for {params.task.frequency:g} Hz superseded")
                return
            self.coefficients_pub.publish(coefficients_message(solution.excitation, params.task.amplitude))
            if self.output_file:
                path = Path(self.output_file)
                path.parent.mkdir(parents=True, exist_ok=True)
                save_coefficients(path, solution.excitation, solution.metrics())
        self.get_logger().info(f"published {params.task.frequency:g} Hz coefficients: J = {solution.J:.6g} "
                               f"(J1 {solution.J1:.4g}, J2 {solution.J2:.4g}) in {solution.solve_seconds:.1f} s"
                               + (f", written to {self.output_file}" if self.output_file else ""))

    # -- live cost -------------------------------------------------------------------------------

    def _joint_state(self, topic: str, msg: JointState) -> tuple[int, float] | None:
        try:
            stamp, position, _ = decode_joint_state(msg)
            self._order[topic].check(stamp)
        except MessageError as exc:
            self.rejections.reject(topic, exc)
            return None
        return stamp, position

    def _add_joint(self, msg: JointState) -> None:
        if (sample := self._joint_state("joint_states", msg)) is not None:
            self.live.joint.append(*sample)

    def _add_desired(self, msg: JointState) -> None:
        if (sample := self._joint_state("desired_joint_states", msg)) is not None:
            self.live.desired.append(*sample)

    def _add_muscle(self, msg: Float64MultiArray) -> None:
        try:
            activation = decode_muscle_states(msg)[:, 1]
        except MessageError as exc:
            self.rejections.reject("muscle_states", exc)
            return
        self.live.effort.append(float(activation @ activation))

    def publish_cost(self) -> None:
        """Timer: take the samples that came since the last tick; publish ``tracking_cost`` once a window is full."""
        for subscription in (self.joint_sub, self.desired_sub, self.muscle_sub):
            take_waiting(subscription, subscription.callback)
        if (cost := self.live.cost(self.task, self.cost_cycles)) is not None:
            self.cost_pub.publish(cost_message(*cost))

    def close(self) -> None:
        """Cancel a running solve, then log the rejected-message count."""
        self._cancel.set()
        super().close()


def main(args: list[str] | None = None) -> int:
    """Console script ``optimizer``."""
    return main_for(Optimizer, args)


if __name__ == "__main__":
    sys.exit(main())
