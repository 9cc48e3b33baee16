"""An rclpy node that watches a running loop, and the live-versus-offline comparison of what it saw.

Used by ``finger-tap bringup`` for its summary, by the ROS tests and by the benchmark. Every
field of every message it takes is checked (:mod:`finger_tap.ros.messages`): a malformed
message is counted and dropped, never fatal. What it keeps is bounded (:data:`HISTORY`
samples per stream, about 10 minutes at 1 kHz), so a long run does not grow its memory.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from finger_tap import contract
from finger_tap.loop.live_cost import StreamHistory, matched_by_stamp
from finger_tap.loop.playback import Playback
from finger_tap.model import Excitation, Plant, State
from finger_tap.optim.task import Task
from finger_tap.optim.tracking import rms_per_window
from finger_tap.ros.messages import (
    JointStream,
    MessageError,
    Rejections,
    decode_cost,
    decode_replan,
    decode_schedule,
    torque_message,
)
from finger_tap.ros.polling import drain, take_waiting
from finger_tap.ros.qos import offered

#: Samples kept per stream (10 min at 1 kHz).
HISTORY = 600_000


class Observer(Node):
    """Records joint_states and desired_joint_states, the schedule entries and the last ``tracking_cost``."""

    def __init__(self, name: str = "finger_tap_observer", capacity: int = HISTORY, replans: bool = False):
        super().__init__(name)
        self.rejections = Rejections(self.get_logger())
        self._joint_stamps = StreamHistory(capacity, 1, np.int64)
        #: theta rad, omega rad/s, arrival (time.monotonic() s), publication (the middleware's source timestamp,
        #: the publisher's system clock, s)
        self._joint = StreamHistory(capacity, 4)
        self._desired_stamps = StreamHistory(capacity, 1, np.int64)
        self._desired = StreamHistory(capacity, 1)  #: theta_d rad
        self.schedule: list[tuple[int, Playback]] = []  #: (joint samples received before, entry): the first two
        #: (the motion's first set and where it ended) and the last 98
        self.cost: tuple[float, float, float] | None = None
        self._joints = JointStream()
        self.joint_sub = self.create_subscription(JointState, contract.JOINT_STATES.name, self._on_joint,
                                                  offered(contract.JOINT_STATES), raw=True)
        self.desired_sub = self.create_subscription(JointState, contract.DESIRED_JOINT_STATES.name, self._on_desired,
                                                    offered(contract.DESIRED_JOINT_STATES), raw=True)
        self.create_subscription(Float64MultiArray, contract.EXCITATION_SCHEDULE.name, self._on_schedule,
                                 offered(contract.EXCITATION_SCHEDULE))
        self.create_subscription(Float64MultiArray, contract.TRACKING_COST.name, self._on_cost,
                                 offered(contract.TRACKING_COST))
        # endpoints only where asked: each one more slows the discovery of the streams (a test that starts the motion
        # at once, with no listener to wait for, then missed its first samples)
        self.replans: deque[dict[str, float]] = deque(maxlen=100_000)  #: replan_stats received, with ``replans``
        if replans:
            self.create_subscription(Float64MultiArray, contract.REPLAN_STATS.name, self._on_replan,
                                     offered(contract.REPLAN_STATS))
        self.torque_pub = None  #: external_torque, created by the first :meth:`torque_listeners`
        # decoding a schedule evaluates the series: load it now, not while 1 kHz streams queue up
        Excitation(1.0, np.zeros(3), np.zeros(3)).evaluate(0.0)
        self.executor_ = SingleThreadedExecutor(context=self.context)
        self.executor_.add_node(self)

    def _on_joint(self, msg: bytes, info: dict) -> None:
        self._add_joint(msg, info)
        take_waiting(self.joint_sub, self._add_joint)

    def _add_joint(self, msg: bytes, info: dict) -> None:
        sent = info.get("source_timestamp")
        self._add(contract.JOINT_STATES.name, msg, self._joint_stamps, self._joint, True, time.monotonic(),
                  sent * 1e-9 if isinstance(sent, int) else math.nan)

    def _on_desired(self, msg: bytes) -> None:
        drain(self.desired_sub, msg, self._add_desired)

    def _add_desired(self, msg: bytes) -> None:
        self._add(contract.DESIRED_JOINT_STATES.name, msg, self._desired_stamps, self._desired, False)

    def _add(self, topic: str, msg: bytes, stamps: StreamHistory, values: StreamHistory, velocity: bool,
             *extra: float) -> None:
        """Keep the stamp and angle (and velocity, and ``extra``) of a checked JointState; count a bad one."""
        try:
            stamp, theta, omega = self._joints.decode(msg)
        except MessageError as exc:
            self.rejections.reject(topic, exc)
            return
        stamps.append(stamp)
        values.append(theta, *((omega,) if velocity else ()), *extra)

    def _on_schedule(self, msg: Float64MultiArray) -> None:
        try:
            entry = (len(self._joint_stamps), decode_schedule(msg))
            self.schedule = [*self.schedule[:2], *self.schedule[2:][-97:], entry]
        except MessageError as exc:
            self.rejections.reject(contract.EXCITATION_SCHEDULE.name, exc)

    def _on_replan(self, msg: Float64MultiArray) -> None:
        try:
            self.replans.append(decode_replan(msg))
        except MessageError as exc:
            self.rejections.reject(contract.REPLAN_STATS.name, exc)

    def _on_cost(self, msg: Float64MultiArray) -> None:
        try:
            self.cost = decode_cost(msg)
        except MessageError as exc:
            self.rejections.reject(contract.TRACKING_COST.name, exc)

    @property
    def stamps(self) -> np.ndarray:
        """joint_states stamps kept, ns (int64)."""
        return self._joint_stamps.rows[:, 0]

    @property
    def theta(self) -> np.ndarray:
        """joint_states positions kept, rad."""
        return self._joint.rows[:, 0]

    @property
    def omega(self) -> np.ndarray:
        """joint_states velocities kept, rad/s."""
        return self._joint.rows[:, 1]

    @property
    def arrivals(self) -> np.ndarray:
        """time.monotonic() at the reception of each kept joint_states, s."""
        return self._joint.rows[:, 2]

    @property
    def sent(self) -> np.ndarray:
        """When the publisher sent each kept joint_states (its system clock, s; NaN if the middleware did not
        say): the simulator's own pace, whatever this node's lag in taking them."""
        return self._joint.rows[:, 3]

    @property
    def desired(self) -> tuple[np.ndarray, np.ndarray]:
        """(stamps ns, theta_d rad) of the kept desired_joint_states."""
        return self._desired_stamps.rows[:, 0], self._desired.rows[:, 0]

    @property
    def received(self) -> int:
        """joint_states received in all (kept or not)."""
        return self._joint_stamps.appended

    def tracking(self) -> tuple[int, float] | None:
        """(samples, RMS deg) of theta - theta_d matched by stamp; None before any match."""
        stamps, error = matched_by_stamp(self.stamps, self.theta, *self.desired)
        if stamps.size == 0:
            return None
        return int(stamps.size), math.degrees(float(np.sqrt(np.mean(error ** 2))))

    def tracking_windows(self, window: float) -> tuple[np.ndarray, np.ndarray]:
        """(window starts s from the first joint_states kept (the motion's start), RMS deg of theta - theta_d matched
        by stamp in each window); a last window the run ended in (its samples covering less than the window: the
        nodes stopping) is left out."""
        stamps, error = matched_by_stamp(self.stamps, self.theta, *self.desired)
        if stamps.size < 2:
            return np.empty(0), np.empty(0)
        t = (stamps - self.stamps[0]) * 1e-9
        starts, rms = rms_per_window(t, error, window)
        spacing = float(np.median(np.diff(t)))
        complete = starts + window <= t[-1] + spacing * 1.5
        return starts[complete], np.degrees(rms[complete])

    def torque_listeners(self) -> int:
        """Subscribers matched to ``external_torque`` (the simulator); the publisher is made by the first call."""
        if self.torque_pub is None:
            self.torque_pub = self.create_publisher(JointState, contract.EXTERNAL_TORQUE.name,
                                                    offered(contract.EXTERNAL_TORQUE))
        return self.torque_pub.get_subscription_count()

    def push(self, pulses: list[tuple[float, float, float]]) -> list[str]:
        """Publish torque pulses ((start s after the motion's start, N m, duration s)) on ``external_torque``, each
        stamped on the motion's clock from the first joint_states received (after :meth:`torque_listeners` said the
        simulator listens); log lines saying what was sent."""
        origin = int(self.stamps[0])
        lines = []
        for start, torque, width in pulses:
            begin = origin + round(start * 1e9)
            self.torque_pub.publish(torque_message(torque, begin))
            self.torque_pub.publish(torque_message(0.0, begin + round(width * 1e9)))
            lines.append(f"perturbation: {torque:g} N m from t = {begin * 1e-9:.3f} s for {width:g} s")
        return lines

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
        """Simulated time covered by the kept joint_states, s."""
        stamps = self.stamps
        return float(stamps[-1] - stamps[0]) * 1e-9 if stamps.size else 0.0

    def close(self) -> None:
        """Remove from the executor and destroy."""
        self.executor_.shutdown()
        self.destroy_node()


@dataclass(frozen=True)
class Agreement:
    """Live loop against the offline simulation of the same set from the same start, angles in deg."""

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
            f"offline tracking RMS   {self.offline_tracking_rms:8.4f} deg  (model simulate, same set and start)",
            f"live vs offline        {self.difference_rms:8.4f} deg RMS, {self.difference_max:.4f} deg max "
            f"({verdict} {limit:g} deg)",
        ]


def compare_offline(plant: Plant, task: Task, excitation: Excitation, start: State, stamps_ns: np.ndarray,
                    theta: np.ndarray, period_ns: int, start_ns: int | None = None) -> Agreement:
    """Compare a live theta(t) with the offline simulation of the same set from ``start``.

    The motion started at ``start_ns`` (default: the first stamp), at phase 0 of ``excitation``;
    samples before it are not compared (a subscriber that matched late misses the first ones).
    ``period_ns`` is the publishing period (to count gaps).
    """
    stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
    origin = int(stamps_ns[0]) if start_ns is None else int(start_ns)
    keep = stamps_ns >= origin
    stamps_ns, theta = stamps_ns[keep], np.asarray(theta, dtype=float)[keep]
    t = (stamps_ns - origin) * 1e-9
    task = task.matching(excitation)
    offline = task.simulate(plant, excitation, start, t_end=max(float(t[-1]), plant.simulation.time_step))
    theta_offline = np.interp(t, offline.t, offline.theta)
    theta_d = task.desired_angle(t)
    diff = np.asarray(theta, dtype=float) - theta_offline

    def rms(x: np.ndarray) -> float:
        return math.degrees(float(np.sqrt(np.mean(x**2))))

    expected = round((stamps_ns[-1] - origin) / period_ns) + 1
    return Agreement(
        samples=int(t.size), duration=float(t[-1]), live_tracking_rms=rms(np.asarray(theta) - theta_d),
        offline_tracking_rms=rms(theta_offline - theta_d), difference_rms=rms(diff),
        difference_max=math.degrees(float(np.max(np.abs(diff)))), missing=max(0, expected - int(t.size)),
    )
