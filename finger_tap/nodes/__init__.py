"""rclpy nodes, one per module, each a thin adapter over :mod:`finger_tap.model` (console scripts of the same name)."""

#: The node executables, installed to ``lib/finger_tap`` for ``ros2 run finger_tap <name>``.
EXECUTABLES = ("excitation_generator", "simulator", "optimizer", "recorder")
