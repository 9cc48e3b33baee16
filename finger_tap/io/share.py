"""Files the package installs to ``share/finger_tap`` (the URDF, the recorder's middleware profile): where they are."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from finger_tap.errors import InputError


def share_directories() -> list[Path]:
    """The ament share directories of finger_tap (a colcon install), the prefix's, then the source tree."""
    roots = [Path(p) / "share" / "finger_tap" for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    return [*roots, Path(sys.prefix) / "share" / "finger_tap", Path(__file__).resolve().parents[2]]


def share_file(relative: str) -> Path:
    """The installed ``share/finger_tap/<relative>`` (ament index, prefix, or source tree)."""
    for root in share_directories():
        path = root / relative
        if path.is_file():
            return path
    raise InputError(f"{relative} not found in {', '.join(str(r) for r in share_directories())}")
