"""``simulator``: integrates the finger under the zero-order hold of ``muscle_excitation``.

Commands are applied in the order received, one per command interval of 1/``command_rate``
s (the generator's ``rate``), each held for that interval: the hold follows the sample
sequence, not the arrival times, so transport latency and executor jitter do not distort
the motion. Each interval is integrated with ``rk4_step`` in equal substeps no longer than
``simulation.time_step``. ``joint_states`` (position, velocity, effort = net muscle torque
r_f F_f - r_e F_e in N m, stamp = simulation time) and ``muscle_states`` are published every
1/``publish_rate`` s of simulation time, in batches per wake-up.

Simulation time waits at one command interval until the first command arrives; the motion
then starts there from the MODEL.md initial state for that command. With ``publish_clock``
and the generator on sim time, the generator's first sample is then stamped with the same
time, so ``joint_states`` and ``desired_joint_states`` share one time line.

``real_time_factor`` > 0 paces ``/clock`` against the wall clock with one timer at
``tick_rate`` that takes the commands that came (their subscription is polled, so they cost no
executor wake-ups of their own) and catches up on what is due; physics follows as the commands for it come
in, and holds the last command only when none has come for ``STALE_COMMAND`` s (the
generator is gone). ``real_time_factor`` 0 runs in lockstep: physics advances only by the
commands it receives, and ``/clock`` moves on by ``lockstep_window`` whenever fewer than half
a window of commands is left unused, so the generator sends a window of commands per exchange
while the simulator still integrates the last one (``/clock`` leads ``joint_states`` by at
most 1.5 windows). Each batch of commands received in one wake-up is integrated in one call
of the compiled :func:`~finger_tap.model.simulation.integrate_held`.
``~/reset`` (std_srvs/Trigger) restarts from the initial state at the current time.
"""

from __future__ import annotations

import math
import sys
import time
from collections import deque

import numpy as np
from rclpy.clock import Clock, ClockType
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from finger_tap.model.parameters import ParameterError
from finger_tap.model.simulation import initial_state, integrate_held, muscle_outputs
from finger_tap.nodes.common import (
    POLLED_QOS,
    STREAM_QOS,
    FingerTapNode,
    PolledCallbackGroup,
    drain,
    main_for,
    take_waiting,
)
from finger_tap.ros.messages import (
    ExcitationStream,
    joint_state_message,
    muscle_states_message,
    set_stamp,
)

NS = 1_000_000_000
#: Paced mode: with no command for this long (wall, s) the last one is held and time goes on.
STALE_COMMAND = 0.5
#: Paced mode re-anchors to the wall clock when it falls this far behind, ns.
MAX_LAG_NS = NS
#: With no command for this long (wall, s), /clock is sent again (its subscribers are best effort).
CLOCK_RETRY = 0.02
#: Before the first command: with a matched generator but no command for this long (wall, s),
#: simulation time moves on by one interval so a sim-time generator wakes again.
FIRST_COMMAND_RETRY = 5.0
#: Lockstep: with no command for this long (wall, s) after the motion started, warn (the loop is stuck).
LOCKSTEP_STALL = 5.0


class Simulator(FingerTapNode):
    """The finger model as a ROS node: muscle_excitation in, joint_states, muscle_states and /clock out."""

    def __init__(self, **kwargs: object):
        super().__init__("simulator", **kwargs)
        self.publish_rate = self.declare_rate("publish_rate", 1000.0,
                                              "joint_states and muscle_states per simulated s, Hz")
        self.command_rate = self.declare_rate("command_rate", 1000.0, "muscle_excitation samples per simulated s "
                                              "(the generator's rate), Hz; each is held for 1/command_rate")
        self.tick_rate = self.declare_rate("tick_rate", 500.0, "wall-clock wake-ups per s when paced, Hz")
        self.rtf = float(self.declare("real_time_factor", 1.0, "simulated s per wall s; 0 = lockstep"))
        self.window_ns = round(NS * float(self.declare(
            "lockstep_window", 0.2, "simulated s of commands the generator sends per /clock step in lockstep")))
        self.publish_clock = bool(self.declare("publish_clock", False, "publish /clock (rosgraph_msgs/Clock)"))
        self.listeners = int(self.declare("wait_for_listeners", 0, "with publish_clock: /clock, and so the motion, "
                                          "starts once joint_states has this many matched subscribers"))
        if self.listeners < 0:
            raise ParameterError(f"node 'simulator': 'wait_for_listeners' must be >= 0, got {self.listeners}")
        if not (math.isfinite(self.rtf) and 0.0 <= self.rtf <= 1000.0):
            raise ParameterError(f"node 'simulator': 'real_time_factor' must be in [0, 1000], got {self.rtf!r}")
        self.slot_ns = round(NS / self.command_rate)
        if self.window_ns < self.slot_ns:
            raise ParameterError("node 'simulator': 'lockstep_window' must be at least 1/command_rate")
        self.substeps = math.ceil(self.slot_ns / NS / self.params.simulation.time_step - 1e-9)
        self.h = self.slot_ns / NS / self.substeps  #: s, RK4 step
        self.publish_every = max(1, round(self.command_rate / self.publish_rate))  #: command intervals
        self._p = self.params.packed()
        self._warm_up()

        self.queue: deque[tuple[float, float]] = deque()
        self.u = (0.0, 0.0)  #: the held command
        self.x: np.ndarray | None = None  #: state (6,), None until the first command
        self.t_ns = 0  #: physics time
        self.slots = 0
        self.held = 0
        self._batch: list[tuple[int, np.ndarray, tuple[float, float]]] = []  #: (stamp ns, state, command) to publish
        #: simulation time (/clock): one interval until the first command, then paced or lockstep
        self.sim_ns = self.slot_ns if self.publish_clock else self.get_clock().now().nanoseconds
        self._anchor = (self.sim_ns, time.monotonic_ns())
        self._last_command = time.monotonic()
        self._matched_at: float | None = None  #: wall time the command subscription first had a publisher

        self.joint_pub = self.create_publisher(JointState, "joint_states", STREAM_QOS)
        self.muscle_pub = self.create_publisher(Float64MultiArray, "muscle_states", STREAM_QOS)
        self.clock_pub = self.create_publisher(ClockMsg, "/clock", 10) if self.publish_clock else None
        self._joint_msg = joint_state_message()
        self._muscle_msg = muscle_states_message()
        self._clock_msg = ClockMsg()
        self._excitations = ExcitationStream()
        paced = self.rtf > 0.0  # paced, the tick takes the commands (no executor wake-up per command)
        self.excitation_sub = self.create_subscription(
            Float64MultiArray, "muscle_excitation", self.on_excitation, POLLED_QOS if paced else STREAM_QOS,
            raw=True, callback_group=PolledCallbackGroup() if paced else None)
        self.create_service(Trigger, "~/reset", self.on_reset)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self.rtf > 0.0:
            self.create_timer(1.0 / self.tick_rate, self.on_tick, clock=steady)
        self.create_timer(CLOCK_RETRY, self.on_idle, clock=steady)
        self._publish_clock()
        self.get_logger().info(
            f"{'lockstep' if self.rtf == 0 else f'real_time_factor {self.rtf:g}'}: commands every "
            f"{self.slot_ns * 1e-6:g} ms, {self.substeps} RK4 steps of {self.h * 1e3:g} ms each, "
            f"publishing every {self.publish_every} command(s)")

    def _warm_up(self) -> None:
        """Load the compiled model functions now, not in the first (timed) wake-up."""
        x = initial_state(self.params, np.zeros(2))
        muscle_outputs(self.params, integrate_held(self._p, x, np.zeros((1, 2)), self.substeps, self.h))

    def on_excitation(self, msg: bytes) -> None:
        """Lockstep (paced, the tick takes them): queue this and every waiting command, then integrate them."""
        batch: list[bytes] = []
        drain(self.excitation_sub, msg, batch.append)
        self._receive(batch)
        self._advance()

    def _receive(self, batch: list[bytes]) -> None:
        """Queue the valid commands of ``batch`` (serialized), in order; count the others."""
        commands, errors = self._excitations.decode(batch)
        for error in errors:  # dropped: the last good command stays held
            self.rejections.reject("muscle_excitation", error)
        self.queue.extend(commands)
        self._last_command = time.monotonic()

    def _take_commands(self) -> None:
        """Paced: take the commands that came since the last tick."""
        batch: list[bytes] = []
        if take_waiting(self.excitation_sub, batch.append):
            self._receive(batch)

    def _start(self) -> None:
        """Begin the motion at the current simulation time from the initial state for the first command."""
        self.t_ns = self.sim_ns
        self._anchor = (self.sim_ns, time.monotonic_ns())
        self.u = self.queue[0]
        self.x = initial_state(self.params, np.array(self.u))
        self._batch.append((self.t_ns, self.x, self.u))
        self.get_logger().info(f"motion starts at t = {self.t_ns * 1e-9:.6f} s")

    def _integrate(self, commands: list[tuple[float, float]]) -> None:
        """Integrate one command interval per command, each held; collect every publish_every-th state."""
        if not commands:
            return
        states = integrate_held(self._p, self.x, np.array(commands), self.substeps, self.h)
        for i in range((-self.slots - 1) % self.publish_every, len(commands), self.publish_every):
            self._batch.append((self.t_ns + (i + 1) * self.slot_ns, states[i], commands[i]))
        self.x, self.u = states[-1], commands[-1]
        self.t_ns += len(commands) * self.slot_ns
        self.slots += len(commands)

    def _advance(self) -> None:
        """Use the queued commands (paced: up to the clock); publish; in lockstep move the clock on."""
        if self.x is None:
            if not self.queue:
                return
            self._start()
        paced = self.rtf > 0.0
        usable = len(self.queue)
        if paced:  # the commands for intervals starting up to the clock
            usable = min(usable, max(0, (self.sim_ns - self.t_ns) // self.slot_ns + 1))
        self._integrate([self.queue.popleft() for _ in range(usable)])
        if paced and time.monotonic() - self._last_command > STALE_COMMAND:
            held = max(0, (self.sim_ns - self.t_ns) // self.slot_ns)  # intervals ending up to the clock
            self.held += held
            self._integrate([self.u] * held)
        self._flush()
        if not paced and self.t_ns > self.sim_ns - self.window_ns // 2:
            self.sim_ns += self.window_ns
            self._publish_clock()

    def on_tick(self) -> None:
        """Paced mode: take the commands that came, move simulation time on with the wall clock, integrate."""
        self._take_commands()
        now = time.monotonic_ns()
        if self.x is not None:
            anchor_sim, anchor_wall = self._anchor
            target = anchor_sim + round((now - anchor_wall) * self.rtf)
            if target - self.sim_ns > MAX_LAG_NS:  # far behind (the machine stalled): do not sprint
                self._anchor = (self.sim_ns, now)
                target = self.sim_ns
            self.sim_ns = max(self.sim_ns, target)
        self._advance()  # the first command starts the motion
        self._publish_clock()

    def on_idle(self) -> None:
        """With no command for a while, resend /clock (a lost one would stall a sim-time generator).

        Before the first command a sim-time generator publishes only when /clock moves on: if its
        first samples were lost (sent before this node's subscription matched), time moves on by
        one interval after :data:`FIRST_COMMAND_RETRY` so it sends the next ones.
        """
        now = time.monotonic()
        if self.x is None and self._matched_at is not None and now - self._matched_at > FIRST_COMMAND_RETRY:
            self.get_logger().warning("no command since the generator matched: moving /clock on by one interval")
            self.sim_ns += self.slot_ns
            self._matched_at = now
        if self.rtf == 0.0 and self.x is not None and now - self._last_command > LOCKSTEP_STALL:
            self.get_logger().warning(
                f"lockstep: no command for {now - self._last_command:.0f} s; physics at t = {self.t_ns * 1e-9:.6f} s "
                f"waits for the commands up to /clock {self.sim_ns * 1e-9:.6f} s", throttle_duration_sec=10.0)
        if now - self._last_command > CLOCK_RETRY:
            self._publish_clock()

    def _publish_clock(self) -> None:
        """Send /clock; before the first command only once a command publisher is matched.

        A sim-time generator sends its first samples on the first /clock it sees: sent before
        this node's subscription matched them, they would be lost and nothing would move. With
        ``wait_for_listeners`` it also waits for that many joint_states subscribers (a recorder
        that must see the motion from its start).
        """
        if self.x is None and self._matched_at is None:
            if (self.excitation_sub.get_publisher_count() == 0
                    or self.joint_pub.get_subscription_count() < self.listeners):
                return
            self._matched_at = time.monotonic()
        if self.clock_pub is not None:
            self._clock_msg.clock.sec, self._clock_msg.clock.nanosec = divmod(self.sim_ns, NS)
            self.clock_pub.publish(self._clock_msg)

    def _flush(self) -> None:
        """Publish joint_states and muscle_states for the states collected since the last flush."""
        if not self._batch:
            return
        states = np.array([x for _, x, _ in self._batch])
        velocity, force, torque = muscle_outputs(self.params, states)
        joint, muscle = self._joint_msg, self._muscle_msg
        for (t_ns, _, u), x, v, f, tau in zip(self._batch, states.tolist(), velocity.tolist(), force.tolist(),
                                             torque.tolist(), strict=True):
            set_stamp(joint, t_ns)
            joint.position[0], joint.velocity[0], joint.effort[0] = x[0], x[1], tau
            self.joint_pub.publish(joint)
            # row m: excitation, activation, fiber_length, fiber_velocity, tendon_force
            muscle.data = [u[0], x[2], x[4], v[0], f[0], u[1], x[3], x[5], v[1], f[1]]
            self.muscle_pub.publish(muscle)
        self._batch.clear()

    def on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """~/reset: back to the initial state (for the held command) at the current time."""
        if self.x is None:
            response.success, response.message = False, "no command received yet"
            return response
        self.x = initial_state(self.params, np.array(self.u))
        self._batch.append((self.t_ns, self.x, self.u))
        self._flush()
        response.success, response.message = True, f"reset at t = {self.t_ns * 1e-9:.6f} s"
        self.get_logger().info(response.message)
        return response

    def close(self) -> None:
        """Log the hold statistics and the rejected-message count."""
        self.get_logger().info(f"{self.slots} command intervals, {self.held} of them held for lack of commands")
        super().close()


def main(args: list[str] | None = None) -> int:
    """Console script ``simulator``."""
    return main_for(Simulator, args)


if __name__ == "__main__":
    sys.exit(main())
