"""What a loop node does for its recorder, so that a recording holds every message from the motion's first sample.

A publisher's messages reach a volatile subscriber only once the two are matched, and discovery
can take seconds on a loaded machine: a recorder started first may still be unknown to a node
that starts publishing (issue 11: ``muscle_excitation`` and ``desired_joint_states`` recorded from
1.5 s after ``joint_states``). And in lockstep the loop runs as fast as it can: a recorder that
falls behind by more than the DDS histories lost messages (8.4 % of joint_states at 1 kHz).

:class:`RecorderLink` (parameter ``wait_for_recorder``: the recorder's node name, '' = none, the
default) gives a node these calls:

- :meth:`RecorderLink.listens`: whether the recorder subscribes to each of the node's publishers'
  topics, each publisher has matched every compatible subscription the graph shows on its topic,
  and the recorder's progress reaches this node. The simulator holds ``/clock`` (so, in
  lockstep, the motion) and the generator its first samples until then.
- :meth:`RecorderLink.sent` and :meth:`RecorderLink.wait_taken` (lockstep): before ``/clock``
  moves on, wait until the recorder has taken every state sample sent, and every command used,
  before the previous step (one window may be in flight, so a recorder that keeps up costs no
  waiting). A message the transport dropped on its way to the recorder then stalls the loop
  until the reliable writer sends it again, while it still holds it, instead of being lost. The recorder
  publishes what it has taken on ``<recorder>/progress`` (std_msgs/String ``topic=sequence``
  pairs: the highest DDS publication sequence number taken per topic, or ``stopped``).
  DDS acknowledgements would not do: a reliable reader acknowledges on receipt, not when the
  recorder takes the message, and without a heartbeat in between an acknowledgement can take the
  writer's heartbeat period (3 s with Fast DDS's defaults, measured: 0.05x real time).
  A recorder that stops (disk full), leaves the graph, or does not move on within
  :data:`WAIT_TIMEOUT` s is no longer waited for (the recording then says what it lacks).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

from rclpy.publisher import Publisher
from rclpy.qos import QoSCompatibility, QoSProfile, ReliabilityPolicy, qos_check_compatible
from std_msgs.msg import String

from finger_tap.ros.polling import PolledCallbackGroup, take_waiting

if TYPE_CHECKING:  # the recorder imports this module's constants without the model (numba) behind FingerTapNode
    from finger_tap.nodes.common import FingerTapNode

#: Wall seconds a lockstep step waits for the recorder to move on before it goes on without it.
WAIT_TIMEOUT = 10.0
#: A wait longer than this (s) is logged (a message the transport dropped, sent again on the writer's heartbeat).
LONG_WAIT = 0.5
#: The recorder's progress topic, relative to its node name.
PROGRESS = "progress"
#: What a stopped recorder publishes on its progress topic.
STOPPED = "stopped"
#: Progress: reliable, the latest only.
PROGRESS_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)


def progress_text(taken: dict[str, int]) -> str:
    """The progress message of a recorder that has taken up to ``taken[topic]`` on each topic."""
    return " ".join(f"{topic}={sequence}" for topic, sequence in sorted(taken.items()))


def parse_progress(text: str) -> dict[str, int] | None:
    """{topic: highest sequence taken} of a progress message; None for ``stopped``."""
    if text.strip() == STOPPED:
        return None
    out = {}
    for pair in text.split():
        topic, _, sequence = pair.rpartition("=")
        if topic and sequence.isdigit():
            out[topic] = int(sequence)
    return out


class RecorderLink:
    """A node's side of the recorder handshake (see the module docstring)."""

    def __init__(self, node: FingerTapNode, waits: str = "the first samples wait until it subscribes to this "
                 "node's topics, and in lockstep /clock waits until it has taken the states") -> None:
        """``waits``: what of the node waits for the recorder, for the parameter's description."""
        self.node = node
        self.name = node.declare("wait_for_recorder", "", f"node name of a recorder: {waits} ('' = no recorder)")
        self._listening = not self.name
        self._given_up = not self.name
        self._sent = 0
        self._targets: dict[str, int] = {}
        self._clock_ns: int | None = None
        self._taken: dict[str, int] = {}
        self._progress = None
        if self.name:
            self._progress = node.create_subscription(String, f"{self.name}/{PROGRESS}", lambda _msg: None,
                                                      PROGRESS_QOS, callback_group=PolledCallbackGroup())

    def listens(self, *publishers: Publisher | None) -> bool:
        """Whether the recorder (if any) subscribes to every one of ``publishers``, each is matched with every
        compatible subscription the graph shows on its topic, and its progress reaches this node. Once true, it
        stays true."""
        if self._listening:
            return True
        if self._progress is None or self._progress.get_publisher_count() == 0:
            return False
        for pub in publishers:
            if pub is None:
                continue
            subscriptions = self.node.get_subscriptions_info_by_topic(pub.topic_name)
            if not any(s.node_name == self.name for s in subscriptions):
                return False
            compatible = sum(qos_check_compatible(pub.qos_profile, s.qos_profile)[0] != QoSCompatibility.ERROR
                             for s in subscriptions)
            if pub.get_subscription_count() < compatible:
                return False
        self._listening = True
        self.node.get_logger().info(f"recorder '{self.name}' subscribes to "
                                    + ", ".join(p.topic_name for p in publishers if p is not None))
        return True

    def sent(self, count: int) -> None:
        """``count`` more messages went out on each of the publishers :meth:`wait_taken` waits for."""
        self._sent += count

    def wait_taken(self, clock_ns: int, publishers: Sequence[Publisher], received: Mapping[str, int]) -> None:
        """Lockstep, before /clock moves on to ``clock_ns``: wait until the recorder has taken what was sent before
        the previous step (one window in flight): on each of ``publishers``' topics every message they sent, and on
        each topic of ``received`` (the commands this node takes) every message up to that sequence number. A /clock
        sent again with the same value is no step."""
        if clock_ns == self._clock_ns:
            return
        self._clock_ns = clock_ns
        now = {p.topic_name: self._sent for p in publishers} | dict(received)
        targets, self._targets = self._targets, now
        if self._given_up or not any(targets.values()):
            return
        started = time.monotonic()
        deadline = started + WAIT_TIMEOUT
        next_look = started + 1.0
        while True:
            self._read_progress()
            behind = {t: n for t, n in targets.items() if self._taken.get(t, 0) < n}
            if self._given_up or not behind:
                waited = time.monotonic() - started
                if waited > LONG_WAIT:
                    self.node.get_logger().info(f"lockstep waited {waited:.2f} s for recorder '{self.name}' to take "
                                                "the previous window")
                return
            now_s = time.monotonic()
            if now_s > deadline:
                self._give_up(", ".join(f"{t}: taken {self._taken.get(t, 0)} of {n}" for t, n in behind.items())
                              + f" after {WAIT_TIMEOUT:g} s")
                return
            if now_s > next_look:  # still there?
                next_look = now_s + 1.0
                if self._progress.get_publisher_count() == 0:
                    self._give_up("it left")
                    return
            time.sleep(0.0005)

    def _read_progress(self) -> None:
        def take(msg: String, _info: dict) -> None:
            taken = parse_progress(msg.data)
            if taken is None:
                self._give_up("it stopped recording")
            else:
                self._taken.update(taken)

        take_waiting(self._progress, take)

    def _give_up(self, why: str) -> None:
        if not self._given_up:
            self._given_up = True
            self.node.get_logger().warning(f"lockstep no longer waits for recorder '{self.name}': {why} (the "
                                           "recording says what it lacks)")
