"""PolledCallbackGroup: the executor never runs these subscriptions; take_waiting gets every sample, in order
(real rclpy, one process, a domain of its own)."""

from __future__ import annotations

import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Float64MultiArray

from finger_tap import contract
from finger_tap.ros.polling import PolledCallbackGroup, take_waiting
from finger_tap.ros.qos import POLLED, offered

pytestmark = pytest.mark.ros


@pytest.fixture
def context(ros_domain):
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


def test_polled_subscription_is_left_to_its_node(context):
    node = rclpy.create_node("polled_test", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    run_by_executor: list[float] = []
    polled = node.create_subscription(Float64MultiArray, "samples", lambda m: run_by_executor.append(m.data[0]),
                                      POLLED, callback_group=PolledCallbackGroup())
    publisher = node.create_publisher(Float64MultiArray, "samples", offered(contract.MUSCLE_EXCITATION))
    deadline = time.monotonic() + 30
    while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    msg = Float64MultiArray()
    for k in range(500):
        msg.data = [float(k)]
        publisher.publish(msg)
    taken: list[float] = []
    while len(taken) < 500 and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)  # the executor runs, but not the polled callback
        take_waiting(polled, lambda m, info: taken.append((m.data[0], info["publication_sequence_number"])))
    assert run_by_executor == []
    assert taken == [(float(k), k + 1) for k in range(500)]  # in order, with the DDS sequence numbers
    executor.shutdown()
    node.destroy_node()
