"""``recorder`` node: finger_tap topics to a rosbag2-compatible MCAP file, and/or live to Rerun.

It records the topics it is asked for (parameter ``topics``, relative names resolved in the
node's namespace; default: every topic of the finger_tap contract) as serialized messages. The
contract's topics are subscribed at once (their types are known), so it listens before the
nodes start; others when discovery finds a publisher. Once publishers appear, each
subscription's QoS is adapted to their offers as ``ros2 bag record`` does (reliable /
transient-local only if every publisher offers it). Each file channel is created at the topic's
first message with the publishers' offered QoS. Every message goes to the sinks:
:class:`~finger_tap.io.mcap_bag.BagWriter` (parameter ``output``) and/or the live Rerun stream
(parameter ``rerun: true``, viewer at ``rerun_url``).

Log time is the receive time on the node's clock (simulation time under ``use_sim_time``);
publish time is the same (rclpy's events executor, which keeps up with several kHz, does not
deliver the DDS message info). SIGINT or SIGTERM stops discovery, takes what the
middleware has already received (until four 50 ms waits in a row find nothing; at most
``drain_timeout`` s, default 5) and closes the file; SIGKILL leaves every completed chunk readable (see
:func:`finger_tap.io.mcap_bag.read_bag`).
On exit it prints one line per topic: messages received and written.
"""

from __future__ import annotations

import importlib
import signal
import sys
import time
from collections import Counter
from collections.abc import Sequence
from functools import partial
from typing import Any

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from finger_tap import contract
from finger_tap.errors import InputError
from finger_tap.io.mcap_bag import DEFAULT_CHUNK_SIZE, BagWriter, QosOffer

#: The finger_tap topic contract, relative to the node's namespace except /clock.
DEFAULT_TOPICS = tuple(t.name for t in contract.TOPICS)
#: Consecutive 50 ms waits without a message that end the drain after SIGINT/SIGTERM.
DRAIN_IDLE = 4


def offer_from_qos(profile: QoSProfile) -> QosOffer:
    """A publisher's offered QoS in rosbag2's terms."""
    return QosOffer(
        history=profile.history.name.lower(), depth=int(profile.depth),
        reliability=profile.reliability.name.lower(), durability=profile.durability.name.lower(),
        deadline=profile.deadline.nanoseconds, lifespan=profile.lifespan.nanoseconds,
        liveliness=profile.liveliness.name.lower(),
        liveliness_lease_duration=profile.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def adapted(offers: Sequence[QoSProfile]) -> tuple[bool, bool]:
    """(reliable, transient-local) request compatible with every offer: each only if all offer it."""
    return (all(o.reliability == ReliabilityPolicy.RELIABLE for o in offers),
            all(o.durability == DurabilityPolicy.TRANSIENT_LOCAL for o in offers))


def request_qos(reliable: bool, latched: bool, depth: int) -> QoSProfile:
    """Subscription QoS: keep-last ``depth``, reliable or best effort, transient-local or volatile."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def message_class(type_name: str) -> type:
    """The Python class of ``pkg/msg/Type``."""
    package, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


class Recorder(Node):
    """Subscribes (serialized) to the requested topics and writes them to the configured sinks."""

    def __init__(self) -> None:
        super().__init__("recorder")
        output = self.declare_parameter("output", "").value
        topics = self.declare_parameter("topics", list(DEFAULT_TOPICS)).value
        chunk_size = self.declare_parameter("chunk_size", DEFAULT_CHUNK_SIZE).value
        compression = self.declare_parameter("compression", "zstd").value
        self._depth = int(self.declare_parameter("queue_depth", 5000).value)
        period = float(self.declare_parameter("discovery_period", 0.1).value)
        live = bool(self.declare_parameter("rerun", False).value)
        rerun_url = self.declare_parameter("rerun_url", "rerun+http://127.0.0.1:9876/proxy").value
        self.drain_timeout = float(self.declare_parameter("drain_timeout", 5.0).value)
        if not output and not live:
            raise InputError("recorder: set parameter 'output' (an .mcap path) and/or 'rerun: true'")
        if self._depth < 1 or period <= 0:
            raise InputError("recorder: queue_depth must be >= 1 and discovery_period > 0 s")
        self.bag = BagWriter(output, int(chunk_size), compression) if output else None
        self.live = None
        if live:
            from finger_tap.io.rerun_views import LiveStream

            self.live = LiveStream.connect(rerun_url)
        self._wanted = {self.resolve_topic_name(t) for t in topics}
        self._subscribed: dict[str, tuple[str, bool, bool, Any]] = {}  # name -> (type, reliable, latched, sub)
        self._confirmed: set[str] = set()  # topics whose subscription matches the publishers' offers
        self.received: Counter[str] = Counter()
        for name in self._wanted:  # the contract's topics at once, before any publisher appears
            topic = contract.BY_BASE.get(name.rsplit("/", 1)[-1])
            if topic is not None:
                self._subscribe(name, topic.type, True, topic.latched)
        # Discovery runs on the steady clock: under use_sim_time there may be no /clock yet.
        self._discovery = self.create_timer(period, self._discover, clock=Clock(clock_type=ClockType.STEADY_TIME))
        if self.live is not None:
            self.create_timer(self.live.period, self.live.flush, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._discover()
        where = output or "(no file)"
        self.get_logger().info(f"recording {', '.join(sorted(self._wanted))} -> {where}"
                               + (f" and Rerun at {rerun_url}" if live else ""))

    def _subscribe(self, name: str, type_name: str, reliable: bool, latched: bool) -> None:
        """(Re)create the serialized subscription of ``name`` with the given QoS."""
        previous = self._subscribed.get(name)
        if previous is not None:
            self.destroy_subscription(previous[3])
        sub = self.create_subscription(message_class(type_name), name, partial(self._on_message, name),
                                       request_qos(reliable, latched, self._depth), raw=True)
        self._subscribed[name] = (type_name, reliable, latched, sub)
        if self.live is not None:
            self.live.add_topic(name, type_name)
        self.get_logger().info(f"subscribed to {name} [{type_name}]"
                               f"{' reliable' if reliable else ' best effort'}{', transient local' if latched else ''}")

    def _discover(self) -> None:
        """Subscribe to wanted topics that now have publishers, adapting the QoS to their offers."""
        for name, types in self.get_topic_names_and_types():
            if name not in self._wanted or name in self._confirmed or not types:
                continue
            infos = self.get_publishers_info_by_topic(name)
            if not infos:
                continue
            want = adapted([i.qos_profile for i in infos])
            current = self._subscribed.get(name)
            if current is None or current[0] != types[0] or current[1:3] != want:
                self._subscribe(name, types[0], *want)
            self._confirmed.add(name)
        if self._confirmed == self._wanted:
            self._discovery.cancel()

    def _register(self, topic: str) -> None:
        """Create the file's channel of ``topic`` with the offers of its publishers, at its first message."""
        infos = self.get_publishers_info_by_topic(topic)
        self.bag.add_topic(topic, self._subscribed[topic][0], [offer_from_qos(i.qos_profile) for i in infos],
                           str(infos[0].topic_type_hash) if infos else "")

    def _on_message(self, topic: str, data: bytes) -> None:
        log_time = self.get_clock().now().nanoseconds
        if self.bag is not None:
            if not self.received[topic]:
                self._register(topic)
            self.bag.write(topic, data, log_time)
        if self.live is not None:
            self.live.push(topic, data, log_time)
        self.received[topic] += 1

    def stop_discovery(self) -> None:
        """No new subscriptions from now on."""
        self._discovery.cancel()

    def close(self) -> None:
        """Finalize the sinks and print what was received and written."""
        if self.live is not None:
            self.live.flush()
        written = {}
        if self.bag is not None:
            self.bag.close()
            written = self.bag.counts()
        for topic in sorted(self.received):
            line = f"recorder: {topic}: received {self.received[topic]}"
            print(line + (f", written {written.get(topic, 0)}" if self.bag is not None else ""), flush=True)
        if self.bag is not None:
            print(f"recorder: {sum(written.values())} messages -> {self.bag.path}", flush=True)


def _executor() -> Any:
    """rclpy's C++ events executor when available, else the default one.

    Measured here: 9 us per raw message with the events executor, 128 us with the
    single-threaded one (which could not keep up with 3 kHz on a shared core).
    """
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        return rclpy.executors.SingleThreadedExecutor()
    return EventsExecutor()


def main(args: list[str] | None = None) -> int:
    """Run the recorder until SIGINT/SIGTERM, then drain and finalize the file."""
    rclpy.init(args=args, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    stop: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, _frame: stop.append(signum))
    try:
        node = Recorder()
    except InputError as exc:
        print(exc, file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = _executor()
    executor.add_node(node)
    try:
        while not stop:
            executor.spin_once(timeout_sec=0.1)
        node.stop_discovery()
        # drain: until DRAIN_IDLE waits in a row found nothing to take (counted in waits, not wall
        # time, so a process starved by a busy machine does not stop early), at most drain_timeout s
        deadline, idle = time.monotonic() + node.drain_timeout, 0
        while idle < DRAIN_IDLE and time.monotonic() < deadline:
            seen = node.received.total()
            executor.spin_once(timeout_sec=0.05)
            idle = idle + 1 if node.received.total() == seen else 0
    finally:
        node.close()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
