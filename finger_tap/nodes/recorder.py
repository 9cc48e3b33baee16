"""``recorder`` node: finger_tap topics to a rosbag2 recording (bag directory or .mcap), and/or live to Rerun.

It records the topics it is asked for (parameter ``topics``, relative names resolved in the
node's namespace; default: every topic of the finger_tap contract) as serialized messages. The
contract's topics are subscribed at once (their types are known), so it listens before the
nodes start; others when discovery finds a publisher. Once publishers appear, each
subscription's QoS is adapted to their offers as ``ros2 bag record`` does (reliable /
transient-local only if every publisher offers it). Each file channel is created at the topic's
first message with the publishers' offered QoS. Every message goes to the sinks:
:class:`~finger_tap.io.bag_writer.BagWriter` (parameter ``output``: a directory, written as
``ros2 bag record -s mcap -o DIR`` writes it, or an ``.mcap`` file) and/or the live Rerun stream
(parameter ``rerun: true``, viewer at ``rerun_url``).

Nothing is lost unseen. The recorder takes the messages on its own timer (``poll_period``, no
executor wake-up per message) with their DDS message info, and counts per publisher the gaps in
the publication sequence numbers and the messages sent before it matched
(:mod:`finger_tap.io.completeness`): written to the bag's metadata (``custom_data``) and printed
on exit. After each take it publishes on ``~/progress`` the highest sequence number taken per
topic, which a lockstep loop waits for (:mod:`finger_tap.nodes.recorder_link`), so the loop never
runs more than a window ahead of it. Subscriptions keep the last ``queue_depth`` (5000, 5 s at
1 kHz) messages not taken yet; 0 keeps all. Log time is the receive time on the node's clock
(simulation time under ``use_sim_time``; otherwise the middleware's receive timestamp); publish
time is the publisher's source timestamp; the MCAP sequence field holds the DDS publication
sequence number.

SIGINT or SIGTERM stops discovery, takes what the middleware has already received (until four
50 ms waits in a row find nothing; at most ``drain_timeout`` s, default 5) and closes the file;
SIGKILL leaves every completed chunk readable. A full disk (ENOSPC) stops the recording: the file
is finalized with everything received (see :mod:`finger_tap.io.bag_writer`), the recorder prints
one error line, unsubscribes (no publisher waits for it any more), and exits with status 1.
On exit it prints one line per topic: messages received, written and missing.
"""

from __future__ import annotations

import importlib
import os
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
from std_msgs.msg import String

from finger_tap import contract
from finger_tap.errors import InputError
from finger_tap.io.bag_writer import DEFAULT_CHUNK_SIZE, BagWriter, DiskFullError
from finger_tap.io.completeness import Completeness
from finger_tap.io.mcap_bag import QosOffer
from finger_tap.io.share import share_file
from finger_tap.nodes.recorder_link import PROGRESS, PROGRESS_QOS, STOPPED, progress_text
from finger_tap.ros.graph import publisher_gid
from finger_tap.ros.polling import PolledCallbackGroup, take_waiting

#: The finger_tap topic contract, relative to the node's namespace except /clock.
DEFAULT_TOPICS = tuple(t.name for t in contract.TOPICS)
#: Consecutive 50 ms waits without a message that end the drain after SIGINT/SIGTERM.
DRAIN_IDLE = 4
#: Exit status after a full disk stopped the recording.
DISK_FULL_STATUS = 1


def adapted(offers: Sequence[QoSProfile]) -> tuple[bool, bool]:
    """(reliable, transient-local) request compatible with every offer: each only if all offer it."""
    return (all(o.reliability == ReliabilityPolicy.RELIABLE for o in offers),
            all(o.durability == DurabilityPolicy.TRANSIENT_LOCAL for o in offers))


def request_qos(reliable: bool, latched: bool, depth: int) -> QoSProfile:
    """Subscription QoS: keep-all (``depth`` 0) or keep-last ``depth``, reliable or best effort, transient-local or
    volatile."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if depth == 0 else HistoryPolicy.KEEP_LAST, depth=max(depth, 1),
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def message_class(type_name: str) -> type:
    """The Python class of ``pkg/msg/Type``."""
    package, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


def _never(*_args: object) -> None:
    """The callback of a polled subscription (the executor never runs it)."""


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
        poll = float(self.declare_parameter("poll_period", 0.005).value)
        live = bool(self.declare_parameter("rerun", False).value)
        rerun_url = self.declare_parameter("rerun_url", "rerun+http://127.0.0.1:9876/proxy").value
        self.drain_timeout = float(self.declare_parameter("drain_timeout", 5.0).value)
        if not output and not live:
            raise InputError("recorder: set parameter 'output' (a bag directory or an .mcap path) and/or "
                             "'rerun: true'")
        if self._depth < 0 or period <= 0 or poll <= 0:
            raise InputError("recorder: queue_depth must be >= 0 (0 = keep all), discovery_period and poll_period "
                             "> 0 s")
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        self.bag = BagWriter(output, int(chunk_size), compression) if output else None
        self.completeness = Completeness()
        if self.bag is not None:
            self.bag.missing_source = lambda: self.completeness.all_missing(sorted(self.received))
        self.live = None
        if live:
            from finger_tap.io.rerun_views import LiveStream

            self.live = LiveStream.connect(rerun_url)
        self._wanted = {self.resolve_topic_name(t) for t in topics}
        self._subscribed: dict[str, tuple[str, bool, bool, Any]] = {}  # name -> (type, reliable, latched, sub)
        self._confirmed: set[str] = set()  # topics whose subscription matches the publishers' offers
        self._polled = PolledCallbackGroup()
        self.received: Counter[str] = Counter()
        self.failed: DiskFullError | None = None
        # what has been taken, for a lockstep loop that waits for this node (finger_tap.nodes.recorder_link)
        self._progress = self.create_publisher(String, f"~/{PROGRESS}", PROGRESS_QOS)
        for name in self._wanted:  # the contract's topics at once, before any publisher appears
            topic = contract.BY_BASE.get(name.rsplit("/", 1)[-1])
            if topic is not None:
                self._subscribe(name, topic.type, True, topic.latched)
        steady = Clock(clock_type=ClockType.STEADY_TIME)  # works before the first /clock under use_sim_time
        self._discovery = self.create_timer(period, self._discover, clock=steady)
        self.create_timer(poll, self.take_all, clock=steady)
        if self.live is not None:
            self.create_timer(self.live.period, self.live.flush, clock=steady)
        self._discover()
        where = output or "(no file)"
        self.get_logger().info(f"recording {', '.join(sorted(self._wanted))} -> {where}"
                               + (f" and Rerun at {rerun_url}" if live else ""))

    def _subscribe(self, name: str, type_name: str, reliable: bool, latched: bool) -> None:
        """(Re)create the serialized subscription of ``name`` with the given QoS (the new one first: what both
        deliver is recorded once, by its sequence number)."""
        previous = self._subscribed.get(name)
        sub = self.create_subscription(message_class(type_name), name, _never,
                                       request_qos(reliable, latched, self._depth), raw=True,
                                       callback_group=self._polled)
        if previous is not None:
            self._take(name, previous[3])
            self.destroy_subscription(previous[3])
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
        self.bag.add_topic(topic, self._subscribed[topic][0], [QosOffer.of(i.qos_profile) for i in infos],
                           str(infos[0].topic_type_hash) if infos else "")

    def take_all(self) -> int:
        """Take every message waiting on every subscription; how many."""
        if self.failed is not None:
            return 0
        taken = sum(self._take(name, entry[3]) for name, entry in list(self._subscribed.items()))
        if self.failed is not None:  # the disk filled up meanwhile: leave, so that no publisher waits for this node
            for _, _, _, sub in self._subscribed.values():
                self.destroy_subscription(sub)
            self._subscribed.clear()
            self._progress.publish(String(data=STOPPED))
        elif taken:
            latest = {t: max(p.last for p in pubs.values()) for t, pubs in self.completeness.publishers.items()}
            self._progress.publish(String(data=progress_text(latest)))
        return taken

    def _take(self, topic: str, subscription: Any) -> int:
        return take_waiting(subscription, partial(self._on_message, topic))

    def _on_message(self, topic: str, data: bytes, info: dict) -> None:
        if self.failed is not None:
            return
        gid = publisher_gid(info)
        sequence = int(info.get("publication_sequence_number") or 0)
        if not self.completeness.seen(topic, gid, sequence):
            return  # delivered again (a latched message to a new subscription)
        log_time = self.get_clock().now().nanoseconds if self._sim_time else \
            int(info.get("received_timestamp") or self.get_clock().now().nanoseconds)
        self.received[topic] += 1
        if self.bag is not None:
            try:
                if not self.bag.has_topic(topic):
                    self._register(topic)
                self.bag.write(topic, data, log_time, int(info.get("source_timestamp") or log_time), sequence)
            except DiskFullError as exc:
                self._stop_on(exc)
                return
        if self.live is not None:
            self.live.push(topic, data, log_time)

    def _stop_on(self, error: DiskFullError) -> None:
        """The disk is full: one error line, no subscription left (nobody waits for this node), stop."""
        self.failed = error
        print(f"recorder: error: {error}", file=sys.stderr, flush=True)
        self._discovery.cancel()  # the subscriptions go once the take in progress is over (take_all)

    def stop_discovery(self) -> None:
        """No new subscriptions from now on."""
        self._discovery.cancel()

    def stopping(self) -> None:
        """Nothing is taken after the drain: a loop waiting for this node must not wait any more."""
        self._progress.publish(String(data=STOPPED))

    def close(self) -> None:
        """Finalize the sinks and print what was received, written and missing."""
        if self.live is not None:
            self.live.flush()
        written: dict[str, int] = {}
        topics = sorted(self.received)
        missing = self.completeness.all_missing(topics)
        if self.bag is not None:
            try:
                self.bag.close()
            except DiskFullError as exc:
                if self.failed is None:
                    self.failed = exc
                    print(f"recorder: error: {exc}", file=sys.stderr, flush=True)
            written = self.bag.counts()
        for topic in topics:
            line = f"recorder: {topic}: received {self.received[topic]}"
            if self.bag is not None:
                line += f", written {written.get(topic, 0)}"
            if missing[topic]:
                line += (f", missing {missing[topic]} ({self.completeness.gaps(topic)} in sequence gaps, "
                         f"{self.completeness.before_first(topic)} sent before the recorder matched)")
            print(line, flush=True)
        if self.bag is not None:
            lacks = sum(missing.values())
            if self.failed is not None:
                note = "; stopped early (disk full): nothing after that is recorded"
            elif lacks:
                note = f"; it lacks {lacks} messages the publishers sent (see its metadata)"
            else:
                note = "; every message the publishers sent since it matched them"
            print(f"recorder: {sum(written.values())} messages -> {self.bag.layout.root}{note}", flush=True)


#: The recorder's own Fast DDS profile (a shared-memory port deep enough for a lockstep window of every topic).
TRANSPORT_PROFILE = "config/recorder_fastdds.xml"


def use_recorder_transport() -> None:
    """Before rclpy starts: with Fast DDS, and no profiles file of the user's, use :data:`TRANSPORT_PROFILE`."""
    if os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") != "rmw_fastrtps_cpp":
        return
    if os.environ.get("FASTDDS_DEFAULT_PROFILES_FILE") or os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE"):
        return
    try:
        os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] = str(share_file(TRANSPORT_PROFILE))
    except InputError:
        pass  # not installed: Fast DDS's defaults


def main(args: list[str] | None = None) -> int:
    """Run the recorder until SIGINT/SIGTERM (or a full disk), then drain and finalize the file."""
    use_recorder_transport()
    rclpy.init(args=args, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    stop: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, _frame: stop.append(signum))
    try:
        node = Recorder()
    except (InputError, DiskFullError) as exc:
        print(f"recorder: error: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = rclpy.executors.SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while not stop and node.failed is None:
            executor.spin_once(timeout_sec=0.1)
        node.stop_discovery()
        # drain: until DRAIN_IDLE waits in a row found nothing to take (counted in waits, not wall
        # time, so a process starved by a busy machine does not stop early), at most drain_timeout s
        deadline, idle = time.monotonic() + node.drain_timeout, 0
        while node.failed is None and idle < DRAIN_IDLE and time.monotonic() < deadline:
            idle = 0 if node.take_all() else idle + 1
            if idle:
                time.sleep(0.05)
    finally:
        node.stopping()
        node.close()
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
    return DISK_FULL_STATUS if node.failed is not None else 0


if __name__ == "__main__":
    sys.exit(main())
