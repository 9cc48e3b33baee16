"""``finger-tap bringup --record``: a recorded bring-up decodes (mcap_ros2) to what the simulator published,
as an independent subscriber saw it, with no gaps."""

from __future__ import annotations

import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from fixtures.rosbags_check import check_recording
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from test_recorder import private_environment

from finger_tap import contract

pytestmark = [pytest.mark.ros, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[1]


def test_recorded_bringup_matches_an_independent_subscriber(tmp_path, ros_domain):
    env = private_environment(tmp_path, ros_domain)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    node = rclpy.create_node("bringup_witness", context=context)
    seen: dict[int, tuple[float, float, float]] = {}

    def on_joint_states(msg: JointState) -> None:
        seen[msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec] = (msg.position[0], msg.velocity[0],
                                                                          msg.effort[0])

    node.create_subscription(JointState, "joint_states", on_joint_states,
                             QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    path = tmp_path / "bringup.mcap"
    try:
        result = subprocess.run(
            [sys.executable, "-m", "finger_tap.cli", "bringup", "--coefficients",
             str(ROOT / "config" / "example_coefficients.yaml"), "--duration", "1.5", "--record", str(path),
             "--run-dir", str(tmp_path / "run"), "--timeout", "120"],  # bringup stops its nodes itself
            env=env, capture_output=True, text=True, timeout=300)
    finally:
        executor.shutdown()
        spinner.join(timeout=10)
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "recorder: " in result.stdout and "exit status: recorder 0" in result.stdout, result.stdout
    check_recording(path)
    # each topic's offered QoS is what its publishing node offers: the contract's, not a default (DDS discovery
    # carries reliability and durability, not history and depth: rosbag2 too writes those as unknown, 0)
    with open(path, "rb") as f:
        offers = {c.topic: yaml.safe_load(c.metadata["offered_qos_profiles"]) or []
                  for c in make_reader(f).get_summary().channels.values()}
    assert {"/excitation_schedule", "/robot_description", "/joint_states"} <= set(offers), offers
    for topic, profiles in offers.items():
        qos = contract.BY_BASE[topic.lstrip("/")].qos
        assert profiles and all((p["reliability"], p["durability"]) == (qos.reliability, qos.durability)
                                for p in profiles), (topic, profiles)
    with open(path, "rb") as f:
        recorded = {(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec): (m.position[0], m.velocity[0], m.effort[0])
                    for _, c, _, m in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                        topics=["/joint_states"], log_time_order=False)}
    stamps = np.array(sorted(recorded))
    gaps = {int(k): int(n) for k, n in zip(*np.unique(np.diff(stamps), return_counts=True), strict=True)}
    assert len(gaps) == 1 and stamps.size > 1000, (stamps.size, gaps)  # 1 kHz, no gaps
    # Where both listened, the recording holds exactly what the witness received. The ends may differ:
    # the simulator publishes from its start, before DDS has matched it with anyone (up to ~0.3 s on
    # this loaded machine), and exits on SIGINT without waiting for acknowledgements (a few tens of ms).
    common = [t for t in seen if stamps[0] <= t <= stamps[-1]]
    assert len(common) > 1000
    wrong = [(t, seen[t], recorded.get(t)) for t in sorted(common) if recorded.get(t) != seen[t]]
    assert not wrong, (len(wrong), wrong[:3])
