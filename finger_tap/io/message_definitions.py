"""Complete ``ros2msg`` message definitions, as rosbag2 stores them in MCAP schemas.

The text comes from the installed ``.msg`` files (``$AMENT_PREFIX_PATH/share/<pkg>/msg/``, then this
interpreter's ``share/``): the type's own text, then each dependency once after a line of 80 ``=``
and ``MSG: <type>``, depth first in sorted order (rosbag2's ``local_message_definition_source``).
"""

from __future__ import annotations

import os
import re
import sys
from functools import cache
from pathlib import Path

from finger_tap.errors import InputError

_PRIMITIVES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
})
_DELIMITER = "=" * 80


def _share_directories() -> list[Path]:
    """Install prefixes' ``share`` dirs: AMENT_PREFIX_PATH (a ROS install), then this interpreter's."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    return [Path(p) / "share" for p in prefixes]


def _msg_file(type_name: str) -> tuple[str, Path]:
    """(package, path of the .msg file) for ``pkg/Type`` or ``pkg/msg/Type``."""
    parts = type_name.split("/")
    if len(parts) == 2:
        package, name = parts
    elif len(parts) == 3 and parts[1] == "msg":
        package, name = parts[0], parts[2]
    else:
        raise InputError(f"message type must be 'package/msg/Type', got {type_name!r}")
    for share in _share_directories():
        path = share / package / "msg" / f"{name}.msg"
        if path.is_file():
            return package, path
    raise InputError(f"no installed definition for message type {type_name!r} "
                     f"(looked in {', '.join(str(s) for s in _share_directories())})")


def _field_types(text: str, package: str) -> list[str]:
    """Sorted, package-qualified non-primitive field types of a .msg text."""
    found = set()
    for line in text.splitlines():
        tokens = line.split("#", 1)[0].split()
        if len(tokens) < 2:
            continue
        base = re.sub(r"(\[[^\]]*\]|<=\d+)+$", "", tokens[0])  # drop array and string bounds
        if base not in _PRIMITIVES:
            found.add(base if "/" in base else f"{package}/{base}")
    return sorted(found)


@cache
def message_definition(type_name: str) -> str:
    """Complete ``ros2msg`` definition of ``type_name`` (e.g. ``sensor_msgs/msg/JointState``).

    The type's own .msg text, then each dependency once, depth first in sorted order, after a line
    of 80 ``=`` and ``MSG: <type as referenced>``: the concatenation rosbag2 stores in MCAP schemas.
    """
    seen: set[str] = set()

    def expand(name: str) -> str:
        package, path = _msg_file(name)
        text = path.read_text()
        out = text
        for dep in _field_types(text, package):
            if dep not in seen:
                seen.add(dep)
                out += f"\n{_DELIMITER}\nMSG: {dep}\n" + expand(dep)
        return out

    return expand(type_name)
