"""``excitation_generator``: evaluates the Fourier excitations at the node clock and publishes them.

Publishes ``muscle_excitation`` (u_flexor, u_extensor) on the sample grid t_k = k / ``rate``
of the node clock (sim time with ``use_sim_time``) and ``desired_joint_states`` (theta_d, its
rate) on every sample of it whose t_k is a multiple of 1 / ``desired_rate`` (default: every
sample; the bring-up sets it to the simulator's ``publish_rate``, so the reference comes at
the rate the motion does). Each wake-up (a timer at ``rate`` on wall time; every ``/clock``
step on sim time) publishes every sample due since the last one, so a late wake-up, or a
lockstep ``/clock`` jump of a whole window, gives a batch and never a gap. Sample k holds
for [t_k, t_k + 1/rate), so its value is the series at the middle of that interval: the
simulator's zero-order hold then has no half-sample lag. The very first sample is the
series at phase 0 instead: the simulator takes its initial activation a(0) = u(0) from it
(MODEL.md section 6), and the motion is sensitive to a(0) (u(T/2) there moves theta by
0.6 deg RMS at 6 Hz; see docs/ROS.md).

Coefficients come from ``coefficients_file`` or the latched topic ``excitation_coefficients``;
a new set takes effect at the next period boundary of the running one (its phase starts
there), never mid-cycle.
"""

from __future__ import annotations

import math
import sys

import numpy as np
from rclpy.clock import Clock, ClockType, JumpThreshold
from rclpy.duration import Duration
from std_msgs.msg import Float64MultiArray

from finger_tap.model.excitation import Excitation, load_coefficients
from finger_tap.model.parameters import ParameterError
from finger_tap.nodes.common import LATCHED_QOS, STREAM_QOS, FingerTapNode, main_for
from finger_tap.ros.messages import (
    ExcitationStream,
    MessageError,
    decode_coefficients,
    joint_state_message,
    set_stamp,
)

#: Largest catch-up batch, s of samples; a longer stall, or time going backwards, restarts the grid at "now".
MAX_CATCH_UP = 1.0
NS = 1_000_000_000
#: On sim time, publish_due also runs this often on the steady clock (s).
RETRY_PERIOD = 0.02


class ExcitationGenerator(FingerTapNode):
    """Fourier-series excitations and the desired motion at ``rate`` Hz on the node clock."""

    def __init__(self, **kwargs: object):
        super().__init__("excitation_generator", **kwargs)
        self.rate = self.declare_rate("rate", 1000.0, "samples per second of muscle_excitation, Hz")
        desired_rate = self.declare_rate("desired_rate", self.rate, "samples per second of desired_joint_states, "
                                         "Hz; rate / desired_rate must be a whole number")
        self.desired_every = round(self.rate / desired_rate)  #: muscle_excitation samples per desired sample
        if self.desired_every < 1 or abs(self.desired_every * desired_rate - self.rate) > 1e-9 * self.rate:
            raise ParameterError(f"node 'excitation_generator': 'desired_rate' must divide 'rate' "
                                 f"({self.rate:g} Hz) a whole number of times, got {desired_rate:g} Hz")
        path = self.declare("coefficients_file", "", "coefficient YAML (paper form) to start with; '' waits "
                            "for excitation_coefficients")
        self.active: Excitation | None = None
        self.pending: Excitation | None = None
        self.period_ns = round(NS / self.rate)  #: sample spacing on the node clock, ns
        self.origin_ns = 0  #: node-clock time of phase 0 of the active set, ns
        self.next_index: int | None = None  #: next sample k (at k * period_ns) to publish
        self.first_ns = -1  #: stamp of the first sample of the grid: the series at phase 0, ns
        # Load the compiled series before the publishers exist: a simulator that sees them matched
        # expects this node to answer its first /clock at once, not after a cold numba load.
        Excitation(1.0, np.zeros(3), np.zeros(3)).evaluate(0.0)
        self.excitation_pub = self.create_publisher(Float64MultiArray, "muscle_excitation", STREAM_QOS)
        self.desired_pub = self.create_publisher(type(joint_state_message()), "desired_joint_states", STREAM_QOS)
        self._excitations = ExcitationStream()
        self._desired_msg = joint_state_message()
        if path:
            self.active = load_coefficients(path, self.params.task.fourier_order)
            self.get_logger().info(f"coefficients from {path}: {self.active.frequency:g} Hz")
        self.coefficients_sub = self.create_subscription(
            Float64MultiArray, "excitation_coefficients", self.on_coefficients, LATCHED_QOS)
        self.sim_time = bool(self.get_parameter("use_sim_time").value)
        self.simulator_listens = False  #: on sim time, the /clock source subscribes to muscle_excitation
        if self.sim_time:
            # on sim time every /clock step is a wake-up (a frozen clock would never fire a timer again)
            self._jump = self.get_clock().create_jump_callback(
                JumpThreshold(min_forward=Duration(nanoseconds=1), min_backward=None, on_clock_change=True),
                post_callback=lambda jump: self.publish_due())
            # and a slow steady-clock retry: a /clock step taken before the callback was armed
            # (at start-up) would otherwise leave its samples unsent until the next step
            steady = Clock(clock_type=ClockType.STEADY_TIME)
            self.retry = self.create_timer(RETRY_PERIOD, self.publish_due, clock=steady)
        else:
            self.timer = self.create_timer(1.0 / self.rate, self.publish_due)

    def on_coefficients(self, msg: Float64MultiArray) -> None:
        """Queue a new set; it starts at the next period boundary (at once if none is running)."""
        try:
            excitation = decode_coefficients(msg, self.params.task.fourier_order)
        except MessageError as exc:
            self.rejections.reject("excitation_coefficients", exc)
            return
        self.get_logger().info(f"new coefficients: {excitation.frequency:g} Hz, A = {excitation.amplitude:g} rad")
        if self.active is None:
            self.active = excitation
        else:
            self.pending = excitation
        self.publish_due()

    def publish_due(self) -> None:
        """Publish every sample t_k <= now not yet published (a batch after a late wake-up)."""
        now = self.get_clock().now().nanoseconds
        if self.active is None or now <= 0:  # no coefficients yet, or use_sim_time before the first /clock
            return
        if self.sim_time and not self.simulator_listens:
            self.simulator_listens = self._clock_source_listens()  # a graph query: only until it holds
            if not self.simulator_listens:
                return  # the samples stay due: sent once the simulator can receive them
        due = now // self.period_ns  # last k with t_k <= now
        if self.next_index is None or not 0 <= due - self.next_index + 1 <= MAX_CATCH_UP * self.rate:
            # first sample, a stall too long to catch up, or time went backwards: restart the grid here
            self.next_index = due
            self.origin_ns = self.first_ns = due * self.period_ns
        if due < self.next_index:
            return
        stamps = np.arange(self.next_index, due + 1, dtype=np.int64) * self.period_ns
        self.next_index = due + 1
        if self.pending is not None:
            period_ns = NS / self.active.frequency
            cycles = math.ceil((stamps[0] - self.origin_ns) / period_ns - 1e-9)
            boundary = self.origin_ns + round(cycles * period_ns)
            # a sample belongs to the new set when the middle of its hold interval is past the boundary
            split = int(np.searchsorted(stamps, boundary - self.period_ns // 2))
            if split < stamps.size:
                self._publish(stamps[:split])
                self.active, self.pending, self.origin_ns = self.pending, None, boundary
                self.get_logger().info(f"switched to {self.active.frequency:g} Hz at t = {boundary * 1e-9:.6f} s")
                stamps = stamps[split:]
        self._publish(stamps)

    def _clock_source_listens(self) -> bool:
        """On sim time, whether a node publishing /clock (the simulator) subscribes to muscle_excitation.

        Samples sent before its subscription is discovered would be lost, and a lockstep simulator
        would wait for them forever; other subscribers (a recorder) do not count.
        """
        clocks = {(e.node_namespace, e.node_name) for e in self.get_publishers_info_by_topic("/clock")}
        return any((e.node_namespace, e.node_name) in clocks
                   for e in self.get_subscriptions_info_by_topic("muscle_excitation"))

    def _publish(self, stamps: np.ndarray) -> None:
        """Publish the samples at ``stamps`` (ns, node clock) of the active set."""
        if stamps.size == 0:
            return
        exc = self.active
        phase = (stamps - self.origin_ns) * 1e-9
        u = np.clip(exc.evaluate(phase + np.where(stamps == self.first_ns, 0.0, 0.5e-9 * self.period_ns)), 0.0, 1.0)
        amplitude = exc.amplitude if exc.amplitude is not None else self.params.task.amplitude
        w = 2.0 * math.pi * exc.frequency
        theta_d = amplitude * np.sin(w * phase)
        omega_d = amplitude * w * np.cos(w * phase)
        d_msg = self._desired_msg
        for data in self._excitations.encode(u):
            self.excitation_pub.publish(data)
        for k in np.flatnonzero(stamps // self.period_ns % self.desired_every == 0).tolist():
            set_stamp(d_msg, stamps[k])
            d_msg.position[0], d_msg.velocity[0] = theta_d[k], omega_d[k]
            self.desired_pub.publish(d_msg)


def main(args: list[str] | None = None) -> int:
    """Console script ``excitation_generator``."""
    return main_for(ExcitationGenerator, args)


if __name__ == "__main__":
    sys.exit(main())
