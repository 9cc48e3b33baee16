"""package.xml names a rosdep key for every runtime import, and every key it names resolves.

The package's third-party imports (its own modules, ``launch/``, every function body) are parsed
and mapped to their distributions; each must appear in requirements.txt (pinned) and in
package.xml as an ``exec_depend`` whose key is either a ROS package, a key of ros/rosdistro's
rosdep/python.yaml (those below were checked there), or a key that rosdep/finger_tap.yaml
defines with that same pip package.
"""

from __future__ import annotations

import ast
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
#: Import name -> (pip distribution, rosdep key).
IMPORTS = {
    "numpy": ("numpy", "python3-numpy"), "scipy": ("scipy", "python3-scipy"), "yaml": ("pyyaml", "python3-yaml"),
    "matplotlib": ("matplotlib", "python3-matplotlib"), "numba": ("numba", "python3-numba"),
    "mcap_ros2": ("mcap-ros2-support", "mcap-ros2-support"), "mcap": ("mcap", "python3-mcap-pip"),
    "cma": ("cma", "python3-cma-pip"), "rerun": ("rerun-sdk", "python3-rerun-sdk-pip"),
    "threadpoolctl": ("threadpoolctl", "python3-threadpoolctl-pip"), "casadi": ("casadi", "casadi-pip"),
    "SALib": ("salib", "python3-salib-pip"),
    "dask": ("dask", "python3-dask-pip"), "distributed": ("distributed", "python3-distributed-pip"),
    "pyarrow": ("pyarrow", "python3-pyarrow-pip"),
}
#: ROS packages imported (their rosdep key is the package name).
ROS_PACKAGES = {"rclpy", "rcl_interfaces", "sensor_msgs", "std_msgs", "rosgraph_msgs", "std_srvs",
                "builtin_interfaces", "ament_index_python", "launch", "launch_ros"}
#: Keys of ros/rosdistro rosdep/python.yaml used here (checked at rosdistro HEAD, 2026-12-16).
ROSDISTRO_KEYS = {"python3-numpy", "python3-scipy", "python3-yaml", "python3-matplotlib", "python3-numba",
                  "mcap-ros2-support", "casadi-pip", "python3-pytest", "python3-rosbags-pip"}


def third_party_imports() -> set[str]:
    names = set()
    for path in [*(ROOT / "finger_tap").rglob("*.py"), *(ROOT / "launch").glob("*.py")]:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
                names.add(node.module.split(".")[0])
    return names - set(sys.stdlib_module_names) - {"finger_tap", "__future__"}


def exec_depends() -> set[str]:
    return {e.text.strip() for e in ET.parse(ROOT / "package.xml").getroot().iter("exec_depend")}


def test_every_runtime_import_has_its_key_in_package_xml():
    imports = third_party_imports()
    unknown = imports - set(IMPORTS) - ROS_PACKAGES
    assert not unknown, f"new third-party imports {sorted(unknown)}: give each a rosdep key (here and package.xml)"
    keys = {IMPORTS[name][1] for name in imports if name in IMPORTS} | (imports & ROS_PACKAGES)
    assert keys <= exec_depends(), f"package.xml lacks {sorted(keys - exec_depends())}"


def test_every_key_resolves_and_every_distribution_is_pinned():
    local = yaml.safe_load((ROOT / "rosdep" / "finger_tap.yaml").read_text())
    pinned = {re.split(r"[=<>]", line)[0].strip().lower()
              for line in (ROOT / "requirements.txt").read_text().splitlines() if "==" in line}
    for key in exec_depends():
        if key in ROS_PACKAGES:
            continue
        assert key in ROSDISTRO_KEYS or key in local, f"{key}: neither a rosdistro key nor in rosdep/finger_tap.yaml"
    for name, (distribution, key) in IMPORTS.items():
        assert distribution in pinned, f"{distribution} (import {name}) is not pinned in requirements.txt"
        if key in local:
            for platform in ("debian", "ubuntu"):
                assert local[key][platform]["pip"]["packages"] == [distribution], (key, platform)
