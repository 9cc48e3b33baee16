"""``excitation_generator``: plays Fourier excitations on the node clock (logic: :mod:`finger_tap.loop.playback`).

Publishes ``muscle_excitation`` on the sample grid t_k = k / ``rate``, ``desired_joint_states``
(theta_d and its rate) every ``rate / desired_rate`` samples, and, on the latched
``excitation_schedule``, every start of a set or of the grid, so a simulator started in any
order stamps its states on this node's clock and starts the motion at a period boundary.
Each wake-up (a timer at ``rate`` on wall time; every ``/clock`` step on sim time) publishes
every sample due since the last one. Coefficients come from ``coefficients_file`` or the
latched ``excitation_coefficients``; a new set starts at the next period boundary, or, if it
names the boundary it was made for (a closed-loop re-plan), there or not at all: one whose
boundary's first sample went out already is dropped, logged and counted.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from rclpy.clock import Clock, ClockType, JumpThreshold
from rclpy.duration import Duration
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from finger_tap import contract
from finger_tap.errors import InputError
from finger_tap.loop.playback import NS, Player
from finger_tap.model import Excitation
from finger_tap.model.excitation import read_coefficient_file
from finger_tap.nodes.common import FingerTapNode, main_for
from finger_tap.nodes.recorder_link import RecorderLink
from finger_tap.ros.messages import ExcitationStream, JointStream, MessageError, decode_coefficients, schedule_message
from finger_tap.ros.qos import offered

#: On sim time, publish_due also runs this often on the steady clock (s): a /clock step taken before the
#: jump callback was armed would otherwise leave its samples unsent until the next step.
RETRY_PERIOD = 0.02


class ExcitationGenerator(FingerTapNode):
    """Fourier-series excitations and the desired motion at ``rate`` Hz on the node clock."""

    def __init__(self, **kwargs: object):
        super().__init__("excitation_generator", **kwargs)
        task = self.task()
        self.order = task.fourier_order
        rate = self.declare_rate("rate", 1000.0, "muscle_excitation samples per second")
        desired_rate = self.declare_rate("desired_rate", rate, "desired_joint_states samples per second; rate / "
                                         "desired_rate must be a whole number")
        path = self.declare("coefficients_file", "", "coefficient YAML (paper form) to start with, and its start "
                            "state if it names one (a periodic optimum); '' waits for excitation_coefficients")
        self.recorder = RecorderLink(self)
        self.parameters_done()
        every = round(rate / desired_rate)
        if every < 1 or abs(every * desired_rate - rate) > 1e-9 * rate:
            raise InputError(f"node 'excitation_generator': 'desired_rate' must divide 'rate' ({rate:g} Hz) a whole "
                             f"number of times, got {desired_rate:g} Hz")
        self.player = Player(task, round(NS / rate), every)
        # Load the compiled series before the publishers exist: a simulator that sees them matched
        # expects this node to answer its first /clock at once, not after a cold numba load.
        Excitation(1.0, np.zeros(3), np.zeros(3)).evaluate(0.0)
        self.excitation_pub = self.create_publisher(Float64MultiArray, contract.MUSCLE_EXCITATION.name,
                                                    offered(contract.MUSCLE_EXCITATION))
        self.desired_pub = self.create_publisher(JointState, contract.DESIRED_JOINT_STATES.name,
                                                 offered(contract.DESIRED_JOINT_STATES))
        self.schedule_pub = self.create_publisher(Float64MultiArray, contract.EXCITATION_SCHEDULE.name,
                                                  offered(contract.EXCITATION_SCHEDULE))
        self._excitations = ExcitationStream()
        self._desired = JointStream()
        if path:
            excitation, start = read_coefficient_file(path, self.order)
            self.player.play(excitation, start)
            self.get_logger().info(f"coefficients from {path}" + (" with its start state" if start is not None else ""))
        self.create_subscription(Float64MultiArray, contract.EXCITATION_COEFFICIENTS.name, self.on_coefficients,
                                 offered(contract.EXCITATION_COEFFICIENTS))
        self.sim_time = bool(self.get_parameter("use_sim_time").value)
        self.simulator_listens = False  #: on sim time, the /clock source subscribes to muscle_excitation
        if self.sim_time:
            # on sim time every /clock step is a wake-up (a frozen clock would never fire a timer again)
            self._jump = self.get_clock().create_jump_callback(
                JumpThreshold(min_forward=Duration(nanoseconds=1), min_backward=None, on_clock_change=True),
                post_callback=lambda jump: self.publish_due())
            self.create_timer(RETRY_PERIOD, self.publish_due, clock=Clock(clock_type=ClockType.STEADY_TIME))
        else:
            self.create_timer(1.0 / rate, self.publish_due)

    def on_coefficients(self, msg: Float64MultiArray) -> None:
        """A new set: it starts at the next period boundary (at once if none is playing), or at the one it names."""
        try:
            excitation, start, boundary_ns = decode_coefficients(msg, self.order)
        except MessageError as exc:
            self.rejections.reject(contract.EXCITATION_COEFFICIENTS.name, exc)
            return
        if self.player.play(excitation, start, boundary_ns) and boundary_ns is None:
            self.get_logger().info(f"new coefficients: {excitation.frequency:g} Hz, A = {excitation.amplitude:g} rad")
        self.publish_due()

    def publish_due(self) -> None:
        """Publish every sample due (a batch after a late wake-up); announce what starts in it first."""
        if self.sim_time and not self.simulator_listens:
            self.simulator_listens = self._clock_source_listens()  # a graph query: only until it holds
            if not self.simulator_listens:
                return  # the samples stay due: sent once the simulator can receive them
        if not self.recorder.listens(self.excitation_pub, self.desired_pub, self.schedule_pub):
            return  # likewise until a recorder asked for listens
        batch = self.player.due(self.get_clock().now().nanoseconds, time.monotonic_ns())
        for line in self.player.events:
            self.get_logger().warning(line)
        self.player.events.clear()
        if batch is None:
            return
        for playback in batch.announcements:
            self.schedule_pub.publish(schedule_message(playback))
            self.get_logger().info(f"playing {playback.excitation.frequency:g} Hz from t = "
                                   f"{playback.set_origin_ns * 1e-9:.6f} s")
        for data in self._excitations.encode(batch.excitation):
            self.excitation_pub.publish(data)
        for data in self._desired.encode(batch.stamps[batch.desired], batch.theta_d, batch.omega_d,
                                         np.zeros(batch.desired.size)):
            self.desired_pub.publish(data)

    def close(self) -> None:
        """Log the sets dropped for arriving after their boundary, then the rejected-message count."""
        if self.player.dropped:
            self.get_logger().info(f"sets made for a boundary and dropped: {self.player.dropped['late']} late, "
                                   f"{self.player.dropped['off_boundary']} off the playing set's boundaries")
        super().close()

    def _clock_source_listens(self) -> bool:
        """On sim time, whether a node publishing /clock (the simulator) subscribes to muscle_excitation.

        Samples sent before its subscription is discovered would be lost, and a lockstep simulator
        would wait for them; other subscribers (a recorder) do not count.
        """
        clocks = {(e.node_namespace, e.node_name) for e in self.get_publishers_info_by_topic(contract.CLOCK.name)}
        return any((e.node_namespace, e.node_name) in clocks
                   for e in self.get_subscriptions_info_by_topic(contract.MUSCLE_EXCITATION.name))


def main(args: list[str] | None = None) -> int:
    """Console script ``excitation_generator``."""
    return main_for(ExcitationGenerator, args)


if __name__ == "__main__":
    sys.exit(main())
