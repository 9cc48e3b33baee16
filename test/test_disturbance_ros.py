"""The disturbance input over ROS: the simulator takes external_torque, rejects bad ones, the bring-up pushes."""

from __future__ import annotations

import math
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rclpy.node import Node
from sensor_msgs.msg import JointState
from test_nodes_ros import COEFFICIENTS, start, wait_motion

from finger_tap import contract
from finger_tap.ros.messages import torque_message
from finger_tap.ros.qos import offered

pytestmark = [pytest.mark.ros, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[1]


def test_bad_torques_are_counted_and_a_good_one_moves_the_finger(loop, tmp_path):
    group, observer = loop
    start(group, observer, tmp_path, ("excitation_generator",), coefficients=COEFFICIENTS)
    wait_motion(observer, group, 0.3)
    node = Node("pusher")
    pub = node.create_publisher(JointState, contract.EXTERNAL_TORQUE.name, offered(contract.EXTERNAL_TORQUE))
    assert observer.spin_until(lambda: pub.get_subscription_count() >= 1, 60)
    for torque in (math.nan, math.inf, -1e3, 11.0):
        pub.publish(torque_message(torque))
    wrong_joint = torque_message(0.05)
    wrong_joint.name = ["wrist"]
    pub.publish(wrong_joint)
    t0 = int(observer.stamps[-1]) + 300_000_000  # 0.3 s ahead of what the observer has seen
    pub.publish(torque_message(1.0, t0))
    pub.publish(torque_message(0.0, t0 + 20_000_000))
    wait_motion(observer, group, 1.5)
    statuses = group.stop(signal.SIGINT)
    node.destroy_node()
    assert statuses["simulator"] == 0
    log = group.log("simulator")
    assert "rejected 5 messages (external_torque: 5)" in log, log
    assert "2 external torques" in log
    stamps, omega = observer.stamps, observer.omega
    assert np.all(np.diff(stamps) == 1_000_000), "joint_states every 1 ms throughout"
    before = (stamps > t0 - 200_000_000) & (stamps <= t0)
    during = (stamps > t0) & (stamps <= t0 + 20_000_000)
    # 1 N m for 20 ms is an impulse of 34 rad/s on the finger's inertia. The muscles' own motion spans up to 11 rad/s
    # of omega in 20 ms at 6 Hz, against the push at some phases: simulated at every phase 2 ms apart over 0.3-1 s,
    # this bound then holds by 11 rad/s or more (0.2 N m, as before, failed it by up to 3.4 rad/s)
    assert np.ptp(omega[during]) > np.ptp(omega[before]) / 10 + 2.0


def test_bringup_perturb_is_checked_before_anything_starts(tmp_path):
    for value, needle in (("1:0.05", "--perturb must be T:TORQUE:DURATION"), ("1:nan:0.05", "TORQUE must be in"),
                          ("1:50:0.05", "TORQUE must be in [-10, 10] N m"), ("99:0.05:0.05", "T must be in [0"),
                          ("1:0.05:-1", "DURATION must be a positive")):
        res = subprocess.run([sys.executable, "-m", "finger_tap.cli", "bringup", "--duration", "5", "--perturb",
                              value, "--run-dir", str(tmp_path)], capture_output=True, text=True, timeout=120)
        assert res.returncode == 2 and needle in res.stderr, res.stderr
        assert len(res.stderr.strip().splitlines()) == 1
