"""An rclpy node that watches a running loop, and the live-versus-offline comparison of what it saw.

Used by ``finger-tap bringup`` for its summary, by the ROS tests and by the benchmark.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from finger_tap.model.excitation import Excitation
from finger_tap.model.parameters import Parameters
from finger_tap.model.simulation import desired_angle, simulate
from finger_tap.nodes.common import LATCHED_QOS, STREAM_QOS, drain
from finger_tap.ros.messages import MessageError, decode_coefficients, decode_cost, stamp_ns


class Observer(Node):
    """Records ``joint_states`` (stamp, theta, wall arrival), coefficient sets and the last ``tracking_cost``."""

    def __init__(self, fourier_order: int, name: str = "finger_tap_observer"):
        super().__init__(name)
        self.order = fourier_order
        self.stamps: list[int] = []  #: ns
        self.theta: list[float] = []  #: rad
        self.arrivals: list[float] = []  #: time.monotonic() at reception, s
        self.coefficients: list[tuple[int, Excitation]] = []  #: (joint samples received before, set)
        self.cost: tuple[float, float, float] | None = None
        self.joint_sub = self.create_subscription(JointState, "joint_states", self._on_joint, STREAM_QOS)
        self.create_subscription(Float64MultiArray, "excitation_coefficients", self._on_coefficients, LATCHED_QOS)
        self.create_subscription(Float64MultiArray, "tracking_cost", self._on_cost, 10)
        # decoding a coefficient set evaluates the series: load it now, not while 1 kHz streams queue up
        Excitation(1.0, np.zeros(3), np.zeros(3)).evaluate(0.0)
        self.executor_ = SingleThreadedExecutor(context=self.context)
        self.executor_.add_node(self)

    def _on_joint(self, msg: JointState) -> None:
        drain(self.joint_sub, msg, self._add_joint)

    def _add_joint(self, msg: JointState) -> None:
        self.stamps.append(stamp_ns(msg))
        self.theta.append(float(msg.position[0]))
        self.arrivals.append(time.monotonic())

    def _on_coefficients(self, msg: Float64MultiArray) -> None:
        try:
            self.coefficients.append((len(self.stamps), decode_coefficients(msg, self.order)))
        except MessageError as exc:
            self.get_logger().warning(f"ignored coefficients: {exc}")

    def _on_cost(self, msg: Float64MultiArray) -> None:
        try:
            self.cost = decode_cost(msg)
        except MessageError as exc:
            self.get_logger().warning(f"ignored tracking_cost: {exc}")

    def spin_until(self, done: Callable[[], bool], timeout: float) -> bool:
        """Spin until ``done()`` (True) or ``timeout`` wall seconds (False)."""
        deadline = time.monotonic() + timeout
        while not done():
            if time.monotonic() > deadline:
                return False
            self.executor_.spin_once(timeout_sec=0.05)
        return True

    @property
    def simulated(self) -> float:
        """Simulated time covered by the received joint_states, s."""
        return (self.stamps[-1] - self.stamps[0]) * 1e-9 if self.stamps else 0.0

    def close(self) -> None:
        """Remove from the executor and destroy."""
        self.executor_.shutdown()
        self.destroy_node()


@dataclass(frozen=True)
class Agreement:
    """Live loop against the offline simulation of the same coefficients over one stretch, angles in deg."""

    samples: int
    duration: float  #: s of simulated time compared
    live_tracking_rms: float  #: RMS of theta_live - theta_d
    offline_tracking_rms: float  #: RMS of theta_offline - theta_d
    difference_rms: float  #: RMS of theta_live - theta_offline
    difference_max: float  #: max |theta_live - theta_offline|
    missing: int  #: joint_states missing from the stretch (stamp gaps)

    def lines(self, limit: float) -> list[str]:
        """Human-readable summary lines; ``limit`` is the agreement target, deg RMS."""
        verdict = "within" if self.difference_rms <= limit else "EXCEEDS"
        return [
            f"compared {self.samples} joint_states over {self.duration:.3f} s simulated"
            + (f" ({self.missing} missing)" if self.missing else ""),
            f"live tracking RMS      {self.live_tracking_rms:8.4f} deg  (theta - theta_d)",
            f"offline tracking RMS   {self.offline_tracking_rms:8.4f} deg  (model simulate, same coefficients)",
            f"live vs offline        {self.difference_rms:8.4f} deg RMS, {self.difference_max:.4f} deg max "
            f"({verdict} {limit:g} deg)",
        ]


def compare_offline(params: Parameters, excitation: Excitation, stamps_ns: np.ndarray, theta: np.ndarray,
                    period_ns: int) -> Agreement:
    """Compare a live theta(t) (from the motion start, the first stamp) with ``simulate`` of the same set.

    ``period_ns`` is the publishing period, used to count missing samples.
    """
    stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
    t = (stamps_ns - stamps_ns[0]) * 1e-9
    amplitude = excitation.amplitude if excitation.amplitude is not None else params.task.amplitude
    task = params.replace(**{"task.frequency": excitation.frequency, "task.amplitude": amplitude})
    offline = simulate(task, excitation, t_end=max(float(t[-1]), task.simulation.time_step))
    theta_offline = np.interp(t, offline.t, offline.theta)
    theta_d = desired_angle(t, amplitude, excitation.frequency)
    diff = np.asarray(theta, dtype=float) - theta_offline

    def rms(x: np.ndarray) -> float:
        return math.degrees(float(np.sqrt(np.mean(x**2))))

    expected = round((stamps_ns[-1] - stamps_ns[0]) / period_ns) + 1
    return Agreement(
        samples=int(t.size), duration=float(t[-1]), live_tracking_rms=rms(np.asarray(theta) - theta_d),
        offline_tracking_rms=rms(theta_offline - theta_d), difference_rms=rms(diff),
        difference_max=math.degrees(float(np.max(np.abs(diff)))), missing=max(0, expected - int(t.size)),
    )
