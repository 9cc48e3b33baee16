"""Known finger_tap traffic for recorder tests and the recording benchmark.

``python -m finger_tap.io.synthetic --rate 1000 --duration 3`` simulates the example coefficient
file offline and publishes the trajectory on the finger_tap topics (issue 4's message layouts),
built with ``finger_tap.ros.messages`` as the nodes build theirs, paced by the wall clock at
``--rate`` Hz, with header stamps and ``/clock`` = simulation time.
Before the first message it waits until every publisher (or those named by ``--match``) is matched
by ``--subscribers`` subscriptions and prints ``{"matched": true}``; after the last it waits for
every reliable message to be acknowledged and prints ``{"published": {topic: count}, ...}``.
Late ticks are published at once, never skipped: each fast topic gets ``rate * duration + 1``
messages. :func:`write_bag` records the same messages straight to a file, without middleware.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from finger_tap.io.mcap_bag import DEFAULT_CHUNK_SIZE, BagWriter, QosOffer
from finger_tap.io.runs import running_cost
from finger_tap.model import Parameters, Trajectory, load_coefficients, load_parameters, simulate
from finger_tap.ros.messages import (
    coefficients_message,
    cost_message,
    excitation_message,
    joint_state_message,
    muscle_states_message,
    set_stamp,
)

#: Topics at the tick rate (the /clock and cost topics have their own rates below).
FAST_TOPICS = ("joint_states", "desired_joint_states", "muscle_excitation", "muscle_states", "/clock")
#: Every topic this publisher can produce.
ALL_TOPICS = (*FAST_TOPICS, "tracking_cost", "excitation_coefficients")
#: tracking_cost is published every this many ticks.
COST_EVERY = 100
EXAMPLE_COEFFICIENTS = Path(__file__).resolve().parents[2] / "config" / "example_coefficients.yaml"


def trajectory(rate: float, duration: float,
               coefficients: Path = EXAMPLE_COEFFICIENTS) -> tuple[Trajectory, Parameters]:
    """Offline simulation of a coefficient file for ``duration`` s sampled at ``rate`` Hz, and its parameters."""
    excitation = load_coefficients(coefficients)
    params = load_parameters(None).replace(**{"task.frequency": excitation.frequency})
    return simulate(params, excitation, t_end=duration, dt_out=1.0 / rate), params


#: Message class of every topic.
TYPES = {"joint_states": JointState, "desired_joint_states": JointState, "/clock": Clock,
         "muscle_excitation": Float64MultiArray, "muscle_states": Float64MultiArray,
         "tracking_cost": Float64MultiArray, "excitation_coefficients": Float64MultiArray}


class Samples:
    """The messages of each sample of a :class:`Trajectory` (times = simulation time)."""

    def __init__(self, traj: Trajectory, params: Parameters, topics: Sequence[str] = ALL_TOPICS,
                 epoch: float = 0.0) -> None:
        """``epoch`` (s) is added to every stamp (and :func:`write_bag` log time): a run on the wall clock."""
        unknown = set(topics) - set(ALL_TOPICS)
        if unknown:
            raise ValueError(f"unknown topics {sorted(unknown)}; choose from {ALL_TOPICS}")
        self.traj = traj
        self.topics = tuple(topics)
        self.params = params
        self.cost = running_cost(traj, params)
        self.epoch = epoch

    def __len__(self) -> int:
        return self.traj.t.size

    def coefficients(self) -> Float64MultiArray:
        """The latched excitation_coefficients message: the example coefficient file, at the task amplitude."""
        return coefficients_message(load_coefficients(EXAMPLE_COEFFICIENTS), self.params.task.amplitude)

    def row(self, i: int) -> list[tuple[str, object]]:
        """(topic, message) of sample ``i`` for every selected topic due at this sample."""
        tr, task = self.traj, self.params.task
        ns = round((self.epoch + tr.t[i]) * 1e9)
        js = joint_state_message()
        js.position[0], js.velocity[0] = float(tr.theta[i]), float(tr.omega[i])
        js.effort[0] = float(tr.muscle_torque[i])
        set_stamp(js, ns)
        desired = joint_state_message()
        phase = 2.0 * math.pi * task.frequency * tr.t[i]
        desired.position[0] = float(tr.theta_desired[i])
        desired.velocity[0] = float(task.amplitude * 2.0 * math.pi * task.frequency * math.cos(phase))
        set_stamp(desired, ns)
        excitation = excitation_message()
        excitation.data = [float(u) for u in tr.excitation[i]]
        states = muscle_states_message()
        states.data = [float(x) for x in np.column_stack([tr.excitation[i], tr.activation[i], tr.fiber_length[i],
                                                          tr.fiber_velocity[i], tr.tendon_force[i]]).ravel()]
        sec, nanosec = divmod(ns, 1_000_000_000)
        out = {"joint_states": js, "desired_joint_states": desired, "muscle_excitation": excitation,
               "muscle_states": states, "/clock": Clock(clock=Time(sec=sec, nanosec=nanosec))}
        if i % COST_EVERY == 0:
            out["tracking_cost"] = cost_message(*self.cost[i])
        return [(name, msg) for name, msg in out.items() if name in self.topics]


def write_bag(path: str | Path, samples: Samples, chunk_size: int = DEFAULT_CHUNK_SIZE) -> dict[str, int]:
    """Record ``samples`` straight to an MCAP file (no middleware; log time = simulation time).

    Returns the messages written per topic (resolved names, as the recorder writes them).
    """
    with BagWriter(path, chunk_size) as bag:
        for name in samples.topics:
            bag.add_topic(resolve(name), f"{TYPES[name].__module__.split('.')[0]}/msg/{TYPES[name].__name__}",
                          [QosOffer(durability="transient_local", depth=1)
                           if name == "excitation_coefficients" else QosOffer(depth=100)])
        if "excitation_coefficients" in samples.topics:
            bag.write("/excitation_coefficients", serialize_message(samples.coefficients()), 0)
        for i in range(len(samples)):
            log_time = round((samples.epoch + samples.traj.t[i]) * 1e9)
            for name, msg in samples.row(i):
                bag.write(resolve(name), serialize_message(msg), log_time)
        return bag.counts()


def resolve(name: str) -> str:
    """Topic name in the root namespace."""
    return name if name.startswith("/") else f"/{name}"


class Traffic(Node):
    """Publishes :class:`Samples` on the finger_tap topics."""

    def __init__(self, samples: Samples) -> None:
        super().__init__("finger_tap_synthetic")
        self.samples = samples
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.pubs = {name: self.create_publisher(TYPES[name], name,
                                                 latched if name == "excitation_coefficients" else 100)
                     for name in samples.topics}
        self.published = dict.fromkeys(samples.topics, 0)

    def wait_matched(self, subscribers: int, timeout: float, topics: Sequence[str] | None = None) -> None:
        """Block until the publishers of ``topics`` (default: all) have ``subscribers`` matched subscriptions."""
        deadline = time.monotonic() + timeout
        waiting = [self.pubs[t] for t in (topics or self.pubs)]
        while any(p.get_subscription_count() < subscribers for p in waiting):
            if time.monotonic() > deadline:
                counts = {n: p.get_subscription_count() for n, p in self.pubs.items()}
                raise TimeoutError(f"subscriptions not matched within {timeout} s: {counts}")
            rclpy.spin_once(self, timeout_sec=0.05)

    def _send(self, name: str, msg: object) -> None:
        self.pubs[name].publish(msg)
        self.published[name] += 1

    def run(self, rate: float) -> None:
        """Publish every sample at ``rate`` Hz of wall time (late ticks at once), then wait for acks."""
        if "excitation_coefficients" in self.pubs:
            self._send("excitation_coefficients", self.samples.coefficients())
        start = time.perf_counter()
        for i in range(len(self.samples)):
            delay = start + i / rate - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            for name, msg in self.samples.row(i):
                self._send(name, msg)
        for pub in self.pubs.values():
            pub.wait_for_all_acked(Duration(seconds=10))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m finger_tap.io.synthetic", description=__doc__.split("\n\n")[0])
    parser.add_argument("--rate", type=float, default=1000.0, help="publish rate, Hz")
    parser.add_argument("--duration", type=float, default=3.0, help="published simulation time, s")
    parser.add_argument("--topics", nargs="+", default=list(ALL_TOPICS), help="topics to publish")
    parser.add_argument("--subscribers", type=int, default=1, help="subscriptions to wait for per topic")
    parser.add_argument("--match", nargs="+", metavar="TOPIC", help="topics to wait for (default: all published)")
    parser.add_argument("--match-timeout", type=float, default=60.0, help="s")
    args = parser.parse_args(argv)
    traj, params = trajectory(args.rate, args.duration)
    rclpy.init()
    node = Traffic(Samples(traj, params, args.topics))
    try:
        node.wait_matched(args.subscribers, args.match_timeout, args.match)
        print(json.dumps({"matched": True}), flush=True)
        start = time.perf_counter()
        node.run(args.rate)
        wall = time.perf_counter() - start
        print(json.dumps({"published": node.published, "wall_s": wall, "samples": int(traj.t.size)}), flush=True)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
