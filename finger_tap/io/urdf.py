"""The finger's URDF (``urdf/finger.urdf``, installed to ``share/finger_tap/urdf``): where it is, its text.

The same file is published on ``robot_description`` (:mod:`finger_tap.nodes.robot_description`), so
robot_state_publisher, RViz and Foxglove draw the finger from ``joint_states``, and is what the Rerun
views load (:mod:`finger_tap.io.rerun_views`), turning its joint :data:`JOINT` from the recorded angles.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from finger_tap.contract import JOINT
from finger_tap.errors import InputError

URDF_NAME = "finger.urdf"
__all__ = ["JOINT", "URDF_NAME", "urdf_path", "urdf_text"]


def _share_directories() -> list[Path]:
    """The ament share directories of finger_tap (a colcon install), the prefix's, then the source tree."""
    roots = [Path(p) / "share" / "finger_tap" for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    return [*roots, Path(sys.prefix) / "share" / "finger_tap", Path(__file__).resolve().parents[2]]


def urdf_path() -> Path:
    """The installed ``urdf/finger.urdf`` (ament index, prefix, or source tree)."""
    for root in _share_directories():
        path = root / "urdf" / URDF_NAME
        if path.is_file():
            return path
    raise InputError(f"urdf/{URDF_NAME} not found in {', '.join(str(r) for r in _share_directories())}")


def urdf_text() -> str:
    """The URDF, as published on robot_description."""
    return urdf_path().read_text()
