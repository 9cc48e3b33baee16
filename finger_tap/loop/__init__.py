"""The live loop's logic, ROS-free: the generator's playback, the simulator's stepping and pacing, the live cost.

The nodes (:mod:`finger_tap.nodes`) only decode messages, call these classes and publish
what they return, so the logic that must be right is tested without rclpy.
"""
