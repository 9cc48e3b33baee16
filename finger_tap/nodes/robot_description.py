"""``robot_description``: the finger's URDF on its latched topic (std_msgs/String, transient local), as
robot_state_publisher publishes it, so RViz and Foxglove on a full ROS install draw the finger from joint_states
(robot_state_publisher takes the same text as its ``robot_description`` parameter for the TF tree)."""

from __future__ import annotations

from rclpy.node import Node
from rclpy.publisher import Publisher
from std_msgs.msg import String

from finger_tap import contract
from finger_tap.io.urdf import urdf_text
from finger_tap.ros.qos import offered


def publish_robot_description(node: Node) -> Publisher:
    """Publish the URDF once on the latched topic; the publisher (keep it: it holds the message for late joiners)."""
    publisher = node.create_publisher(String, contract.ROBOT_DESCRIPTION.name, offered(contract.ROBOT_DESCRIPTION))
    publisher.publish(String(data=urdf_text()))
    return publisher
