"""The finger's URDF (``urdf/finger.urdf``, installed to ``share/finger_tap/urdf``): where it is, its text.

The same file is published on ``robot_description`` (:mod:`finger_tap.nodes.robot_description`), so
robot_state_publisher, RViz and Foxglove draw the finger from ``joint_states``, and is what the Rerun
views load (:mod:`finger_tap.io.rerun_views`), turning its joint :data:`JOINT` from the recorded angles.
"""

from __future__ import annotations

from pathlib import Path

from finger_tap.contract import JOINT
from finger_tap.io.share import share_file

URDF_NAME = "finger.urdf"
__all__ = ["JOINT", "URDF_NAME", "urdf_path", "urdf_text"]


def urdf_path() -> Path:
    """The installed ``urdf/finger.urdf`` (ament index, prefix, or source tree)."""
    return share_file(f"urdf/{URDF_NAME}")


def urdf_text() -> str:
    """The URDF, as published on robot_description."""
    return urdf_path().read_text()
