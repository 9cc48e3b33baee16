"""launch/finger_tap.launch.py: imported where launch_ros exists; always in step with the bring-up."""

from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

import pytest

LAUNCH = Path(__file__).resolve().parents[1] / "launch" / "finger_tap.launch.py"


def test_launch_file_takes_its_nodes_from_the_bringup():
    tree = ast.parse(LAUNCH.read_text())
    imported = {(n.module, a.name) for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) for a in n.names}
    assert ("finger_tap.commands.bringup", "node_processes") in imported
    assert any(isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description" for n in tree.body)


def test_launch_file_imports_and_describes_the_nodes():
    pytest.importorskip("launch_ros", reason="launch_ros is not installable from PyPI; checked on a ROS install")
    spec = importlib.util.spec_from_file_location("finger_tap_launch", LAUNCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    names = {a.name for a in description.entities if hasattr(a, "name") and hasattr(a, "default_value")}
    assert {"frequency", "coefficients", "real_time_factor"} <= names
