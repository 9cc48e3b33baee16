"""rclpy QoS profiles: the contract's offers (:mod:`finger_tap.contract`) and the subscribers' requests."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from finger_tap.contract import Qos, Topic


def profile(qos: Qos) -> QoSProfile:
    """The rclpy profile of a contract QoS (keep last)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=qos.depth,
        reliability=ReliabilityPolicy.RELIABLE if qos.reliability == "reliable" else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if qos.durability == "transient_local"
                    else DurabilityPolicy.VOLATILE))


def offered(topic: Topic) -> QoSProfile:
    """What the topic's publisher offers (and what a matching subscriber may request)."""
    return profile(topic.qos)


#: Streams a node takes on its own timer (:class:`~finger_tap.ros.polling.PolledCallbackGroup`), reliable:
#: two seconds of commands at 1 kHz (a simulator starved by a busy machine loses none; 500 lost some at
#: load 12), and what bounds the memory a flood can take: 2000 messages of whatever size they come in
#: (160 MB for a flood of 10000-value arrays).
POLLED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000, reliability=ReliabilityPolicy.RELIABLE)
#: Monitoring streams taken on a timer (the optimizer's live cost): best effort, so a monitor that reads late
#: never holds up the loop it watches (a reliable reader that falls behind makes the publisher wait for its
#: acknowledgements and, in lockstep at 1 kHz, fail to publish); 1 s at 1 kHz between reads at 10 Hz.
MONITOR = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
