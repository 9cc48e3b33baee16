"""``simulator``: the finger under the zero-order hold of ``muscle_excitation`` (logic: :mod:`finger_tap.loop`).

Follows the generator's ``excitation_schedule``: each command holds over its own sample
interval (by publication sequence number, not arrival time), states are stamped on the
generator's clock, and the motion starts at a period boundary of the playing set from the
set's start state (:mod:`finger_tap.loop.stepper`). Publishes ``joint_states`` (``mcp``:
position, velocity, effort = net muscle torque r_f F_f - r_e F_e in N m) and
``muscle_states`` every 1/``publish_rate`` s of simulation time, and, with ``publish_clock``,
``/clock``, paced against the wall clock or in lockstep (:mod:`finger_tap.loop.simulator_loop`).
``~/reset`` (std_srvs/Trigger) restarts the motion from the start state at the next period
boundary. ``external_torque`` (sensor_msgs/JointState, effort of joint ``mcp``, N m) is a
disturbance on the joint, held from its stamp until the next message; a malformed, non-finite
or out-of-range one is rejected and counted like every bad message.
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace

import numpy as np
from rclpy.clock import Clock, ClockType
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from finger_tap import contract
from finger_tap.errors import InputError
from finger_tap.loop.simulator_loop import Output, SimulatorLoop
from finger_tap.loop.stepper import OTHER_PROCESS, Sample, Stepper
from finger_tap.model.simulation import load_stream_kernels, muscle_outputs
from finger_tap.nodes.common import FingerTapNode, main_for
from finger_tap.nodes.recorder_link import RecorderLink
from finger_tap.nodes.robot_description import publish_robot_description
from finger_tap.ros.graph import PublisherNames, full_name, participant
from finger_tap.ros.messages import (
    ExcitationStream,
    JointStream,
    MessageError,
    MuscleStream,
    decode_schedule,
    decode_torque,
)
from finger_tap.ros.polling import PolledCallbackGroup, take_waiting
from finger_tap.ros.qos import POLLED, offered

NS = 1_000_000_000
#: Housekeeping period (/clock before the first command, retries, warnings), s of wall time.
IDLE_PERIOD = 0.02
#: Idle calls between two checks for other /clock publishers (a graph query).
CLOCK_CHECK_EVERY = 50


class Simulator(FingerTapNode):
    """The finger model as a ROS node: muscle_excitation in, joint_states, muscle_states and /clock out."""

    def __init__(self, **kwargs: object):
        super().__init__("simulator", **kwargs)
        plant, task = self.plant(), self.task()
        publish_rate = self.declare_rate("publish_rate", 1000.0, "joint_states and muscle_states per simulated s")
        command_rate = self.declare_rate("command_rate", 1000.0, "muscle_excitation samples per simulated s (the "
                                         "generator's rate); each holds for 1/command_rate")
        tick_rate = self.declare_rate("tick_rate", 500.0, "wall-clock wake-ups per s when paced")
        rtf = self.declare("real_time_factor", 1.0, "simulated s per wall s; 0 = lockstep (needs publish_clock)",
                           low=0.0, high=1000.0)
        window = self.declare("lockstep_window", 0.2, "simulated s of commands the generator sends per /clock "
                              "step in lockstep", unit="s", low=1e-6, high=10.0)
        publish_clock = self.declare("publish_clock", False, "publish /clock (rosgraph_msgs/Clock): this node owns "
                                     "simulation time")
        self.listeners = self.declare("wait_for_listeners", 0, "with publish_clock: /clock, and so the motion, "
                                      "starts once joint_states has this many matched subscribers", low=0, high=1000)
        self.recorder = RecorderLink(self)
        self.parameters_done()
        period = round(NS / command_rate)
        if rtf != 1.0 and not publish_clock:
            raise InputError("node 'simulator': 'real_time_factor' other than 1 needs 'publish_clock' true (without "
                             "it, simulation time is the node clock the generator shares)")
        if round(NS * window) < period:
            raise InputError("node 'simulator': 'lockstep_window' must be at least 1/command_rate")
        every = round(command_rate / publish_rate)
        if every < 1 or abs(every * publish_rate - command_rate) > 1e-9 * command_rate:
            raise InputError(f"node 'simulator': 'publish_rate' must divide 'command_rate' ({command_rate:g} Hz) a "
                             f"whole number of times, got {publish_rate:g} Hz")
        self.plant_ = plant
        stepper = Stepper(plant, task, period, every)
        self.loop = SimulatorLoop(stepper, real_time_factor=rtf, publish_clock=publish_clock,
                                  window_ns=round(NS * window))
        # load the compiled model (and the series of a start state) now, not in the first timed wake-up
        load_stream_kernels(plant, stepper.substeps, stepper.h)

        self.joint_pub = self.create_publisher(JointState, contract.JOINT_STATES.name, offered(contract.JOINT_STATES))
        self.muscle_pub = self.create_publisher(Float64MultiArray, contract.MUSCLE_STATES.name,
                                                offered(contract.MUSCLE_STATES))
        self.clock_pub = self.create_publisher(ClockMsg, contract.CLOCK.name, offered(contract.CLOCK)) \
            if publish_clock else None
        self.robot_description = publish_robot_description(self)
        self._joints, self._muscles, self._clock_msg = JointStream(), MuscleStream(), ClockMsg()
        self._excitations = ExcitationStream()
        self._sources = PublisherNames(self, contract.MUSCLE_EXCITATION.name)
        self._schedule_sources = PublisherNames(self, contract.EXCITATION_SCHEDULE.name)
        self._schedule_info: dict | None = None  #: MessageInfo of the last schedule entry
        self._clock_sources = PublisherNames(self, contract.CLOCK.name)
        self._foreign_clocks: set[str] = set()  #: other nodes publishing /clock, reported once each
        self._idle_calls = 0
        paced = rtf > 0.0  # paced, the tick takes the commands (no executor wake-up per command)
        self.excitation_sub = self.create_subscription(
            Float64MultiArray, contract.MUSCLE_EXCITATION.name, self.on_excitation,
            POLLED if paced else offered(contract.MUSCLE_EXCITATION), raw=True,
            callback_group=PolledCallbackGroup() if paced else None)
        self.create_subscription(Float64MultiArray, contract.EXCITATION_SCHEDULE.name, self.on_schedule,
                                 offered(contract.EXCITATION_SCHEDULE))
        self.create_subscription(JointState, contract.EXTERNAL_TORQUE.name, self.on_torque,
                                 offered(contract.EXTERNAL_TORQUE))
        self.create_service(Trigger, "~/reset", self.on_reset)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if paced:
            self.create_timer(1.0 / tick_rate, self.on_tick, clock=steady)
        self.create_timer(IDLE_PERIOD, self.on_idle, clock=steady)
        self.get_logger().info(
            f"{'lockstep' if rtf == 0 else f'real_time_factor {rtf:g}'}: commands every {period * 1e-6:g} ms, "
            f"{stepper.substeps} RK4 steps of {stepper.h * 1e3:g} ms each, publishing every {every} command(s)")

    def on_schedule(self, msg: Float64MultiArray, info: dict) -> None:
        """A schedule entry from the generator: what to follow, and when each command holds."""
        try:
            playback = decode_schedule(msg, self._schedule_sources.of(info))
        except MessageError as exc:
            self.rejections.reject(contract.EXCITATION_SCHEDULE.name, exc)
            return
        self._schedule_info = info
        self._publish(self.loop.on_schedule(playback))

    def on_excitation(self, first: bytes, info: dict) -> None:
        """Lockstep (paced, the tick takes them): this and every waiting command, integrated at once."""
        batch = [(first, info)]
        take_waiting(self.excitation_sub, lambda data, i: batch.append((data, i)))
        self._publish(self.loop.on_commands(self._decode(batch), time.monotonic_ns()))

    def on_tick(self) -> None:
        """Paced: take the commands that came, move simulation time on, integrate what is due."""
        batch: list[tuple[bytes, dict]] = []
        take_waiting(self.excitation_sub, lambda data, info: batch.append((data, info)))
        wall = time.monotonic_ns()
        self._publish(self.loop.on_commands(self._decode(batch), wall))
        self._publish(self.loop.on_tick(wall, self.get_clock().now().nanoseconds))

    def on_idle(self) -> None:
        """/clock before the first command (once the generator, and the listeners asked for, are matched); the
        schedule's publisher once discovery names it."""
        playback = self.loop.stepper.playback
        if playback is not None and not playback.source and self._schedule_info is not None:
            if name := self._schedule_sources.of(self._schedule_info):
                self.loop.on_schedule(replace(playback, source=name))
        ready = (self.excitation_sub.get_publisher_count() > 0
                 and self.joint_pub.get_subscription_count() >= self.listeners
                 and self.recorder.listens(self.joint_pub, self.muscle_pub, self.clock_pub))
        self._publish(self.loop.on_idle(time.monotonic_ns(), ready))
        self._idle_calls += 1
        if self.clock_pub is not None and self._idle_calls % CLOCK_CHECK_EVERY == 0:
            self._check_clock_publishers()

    def _check_clock_publishers(self) -> None:
        """Report every other node that publishes /clock: simulation time is this node's, theirs corrupts it."""
        me = full_name(self.get_namespace(), self.get_name())
        others = set(self._clock_sources.nodes()) - {me}
        for name in sorted(others - self._foreign_clocks):
            self.get_logger().error(f"'{name}' also publishes /clock: simulation time is this node's; every node on "
                                    "sim time now sees two time lines (stop it). The generator waits while its "
                                    "clock runs behind, so stamps stay in order")
        self._foreign_clocks = others

    def on_torque(self, msg: JointState) -> None:
        """A disturbance: hold this torque on the joint from its stamp until the next one."""
        try:
            stamp, torque = decode_torque(msg)
        except MessageError as exc:
            self.rejections.reject(contract.EXTERNAL_TORQUE.name, exc)
            return
        self.loop.stepper.apply_torque(torque, stamp)
        self.get_logger().info(f"external torque {torque:g} N m from t = {stamp * 1e-9:.6f} s"
                               + (" (at once)" if stamp == 0 else ""))

    def on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """~/reset: restart the motion from the start state at the next period boundary."""
        stepper = self.loop.stepper
        response.success = stepper.started
        response.message = (f"reset at t = {stepper.t_ns * 1e-9:.6f} s: restarting at the next period boundary"
                            if stepper.started else "the motion has not started")
        stepper.reset()
        self._publish(Output(info=stepper.take_events()))
        return response

    def _source_of(self, info: dict) -> str:
        """The node that sent a command. Before discovery names it: '' if it is the schedule's process, else the
        other process's GID prefix (a foreign flood is rejected from its first message, not accepted as late)."""
        name = self._sources.of(info)
        if name or self._schedule_info is None or participant(info) == participant(self._schedule_info):
            return name
        return OTHER_PROCESS + participant(info).hex()

    def _decode(self, batch: list[tuple[bytes, dict]]):
        commands, errors = self._excitations.decode(batch, self._source_of)
        for error in errors:  # dropped: the last good command stays held
            self.rejections.reject(contract.MUSCLE_EXCITATION.name, error)
        return commands

    def _publish(self, out: Output) -> None:
        for line in out.info:
            self.get_logger().info(line)
        for line in out.warnings:
            self.get_logger().warning(line, throttle_duration_sec=10.0)
        if out.samples:
            self._publish_states(out.samples)
            self.recorder.sent(len(out.samples))
        if out.clock_ns is not None and self.clock_pub is not None:
            if self.loop.lockstep:  # the recorder keeps up: the loop never runs more than a window ahead of it
                self.recorder.wait_taken(out.clock_ns, (self.joint_pub, self.muscle_pub),
                                         {self.excitation_sub.topic_name: (self.loop.stepper.next_sequence or 1) - 1})
            self._clock_msg.clock.sec, self._clock_msg.clock.nanosec = divmod(out.clock_ns, NS)
            self.clock_pub.publish(self._clock_msg)

    def _publish_states(self, samples: list[Sample]) -> None:
        """joint_states and muscle_states of each sample, serialized a batch at a time."""
        x = np.array([s.state for s in samples])
        u = np.array([s.command for s in samples])
        velocity, force, torque = muscle_outputs(self.plant_, x)
        joints = self._joints.encode([s.stamp_ns for s in samples], x[:, 0], x[:, 1], torque)
        # row m: excitation, activation, fiber_length, fiber_velocity, tendon_force
        muscles = self._muscles.encode(np.column_stack([u[:, 0], x[:, 2], x[:, 4], velocity[:, 0], force[:, 0],
                                                        u[:, 1], x[:, 3], x[:, 5], velocity[:, 1], force[:, 1]]))
        for joint, muscle in zip(joints, muscles, strict=True):
            self.joint_pub.publish(joint)
            self.muscle_pub.publish(muscle)

    def close(self) -> None:
        """Log the hold statistics and the rejected-message count."""
        counts = self.loop.stepper.counts
        self.get_logger().info(
            f"{counts['intervals']} command intervals: {counts['held']} held for lack of commands, {counts['lost']} "
            f"lost in transport, {counts['late']} late, {counts['foreign']} from another publisher, "
            f"{counts['before_start']} before the motion started; {counts['torques']} external torques")
        if counts["refused_schedules"]:
            self.get_logger().info(f"{counts['refused_schedules']} excitation_schedule entries off this node's /clock "
                                   f"refused, with {counts['off_clock']} of their commands")
        stream = self._excitations
        self.get_logger().info(f"{stream.never_arrived} muscle_excitation messages never arrived (missing from their "
                               f"publishers' sequence numbers); {stream.before_first_seen} published before the first "
                               "this node took from their publisher (before the two matched)")
        super().close()


def main(args: list[str] | None = None) -> int:
    """Console script ``simulator``."""
    return main_for(Simulator, args)


if __name__ == "__main__":
    sys.exit(main())
