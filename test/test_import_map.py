"""The layers import one way: every import of the package against the map in docs/CONTRIBUTING.md."""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: Top-level modules that are ROS: rclpy, its message packages and ROS tooling.
ROS_MODULES = frozenset({"rclpy", "rcl_interfaces", "std_msgs", "sensor_msgs", "rosgraph_msgs", "std_srvs",
                         "builtin_interfaces", "launch", "launch_ros"})


@dataclass(frozen=True)
class Layer:
    name: str
    modules: tuple[str, ...]
    may_import: frozenset[str]
    ros_free: bool


def read_map(contributing: Path) -> list[Layer]:
    """The layer table after the ``<!-- import map`` marker of CONTRIBUTING.md."""
    text = contributing.read_text()
    table = text[text.index("<!-- import map"):].splitlines()[3:]
    layers = []
    for row in table:
        if not row.startswith("|"):
            break
        name, modules, _, may, ros_free = (cell.strip() for cell in row.strip("|").split("|"))
        layers.append(Layer(name, tuple(re.findall(r"`([\w.]+)`", modules)),
                            frozenset(m.strip() for m in may.split(",") if m.strip()), ros_free == "yes"))
    return layers


def layer_of(module: str, layers: list[Layer]) -> Layer | None:
    """The layer of ``module``: the one naming the longest prefix of it."""
    best: tuple[int, Layer] | None = None
    for layer in layers:
        for prefix in layer.modules:
            if (module == prefix or module.startswith(prefix + ".")) and (best is None or len(prefix) > best[0]):
                best = (len(prefix), layer)
    return None if best is None else best[1]


def imports(path: Path, module: str) -> list[tuple[str, int]]:
    """(imported module, line) of every import in a file, relative ones resolved."""
    tree = ast.parse(path.read_text(), str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([base] if base else []))
            found += [(f"{base}.{alias.name}" if base.startswith("finger_tap") else base, node.lineno)
                      for alias in node.names]
    return found


def violations(package_root: Path, layers: list[Layer]) -> list[str]:
    """Every import against the map, as 'file:line: what'."""
    problems = []
    for path in sorted(package_root.rglob("*.py")):
        module = ".".join(path.relative_to(package_root.parent).with_suffix("").parts).removesuffix(".__init__")
        own = layer_of(module, layers)
        if own is None:
            problems.append(f"{path}: module {module} is in no layer of the map")
            continue
        for target, line in imports(path, module):
            where = f"{path.relative_to(package_root.parent)}:{line}"
            if target.startswith("finger_tap"):
                other = layer_of(target, layers)
                if other is not None and other is not own and other.name not in own.may_import:
                    problems.append(f"{where}: {own.name} ({module}) imports {other.name} ({target})")
            elif own.ros_free and target.split(".")[0] in ROS_MODULES:
                problems.append(f"{where}: ROS-free {own.name} ({module}) imports {target}")
    return problems


LAYERS = read_map(ROOT / "docs" / "CONTRIBUTING.md")


def test_the_map_names_every_layer_once_and_only_lower_ones():
    names = [layer.name for layer in LAYERS]
    assert names[:3] == ["base", "model", "optim"] and len(set(names)) == len(names)
    for k, layer in enumerate(LAYERS):
        assert layer.may_import <= set(names[:k]), f"{layer.name} may import a layer above it"


def test_the_package_imports_one_way():
    assert violations(ROOT / "finger_tap", LAYERS) == []


def _package(tmp_path: Path, files: dict[str, str]) -> Path:
    root = tmp_path / "finger_tap"
    for name, text in {"__init__.py": "", "model/__init__.py": "", "nodes/__init__.py": "", **files}.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    return root


@pytest.mark.parametrize("source, expected", [
    ("from finger_tap.nodes import common\n", "model (finger_tap.model.bad) imports nodes (finger_tap.nodes.common)"),
    ("def f():\n    from ..nodes.simulator import Simulator\n", "model (finger_tap.model.bad) imports nodes"),
    ("import rclpy.node\n", "ROS-free model (finger_tap.model.bad) imports rclpy.node"),
])
def test_an_upward_import_fails_the_check(tmp_path, source, expected):
    """The test of the test: a model module that imports a node (absolute, or relative inside a function),
    or rclpy, is reported; the same import from a node is not."""
    root = _package(tmp_path, {"model/bad.py": source})
    found = violations(root, LAYERS)
    assert len(found) == 1 and expected in found[0], found
    fine = _package(tmp_path / "ok", {"nodes/fine.py": "from finger_tap.model import plant\nimport rclpy\n"})
    assert violations(fine, LAYERS) == []


#: What a node or the simulate command must not load at start-up: the solver's, the collocation's, the
#: population study's and the viewer's dependencies (cma and scipy.stats alone cost about 1.5 s of CPU).
HEAVY = ("cma", "scipy.stats", "scipy.optimize", "casadi", "dask", "distributed", "pyarrow", "rerun", "matplotlib")


@pytest.mark.parametrize("module", ["finger_tap.nodes.simulator", "finger_tap.nodes.excitation_generator",
                                    "finger_tap.nodes.recorder", "finger_tap.commands.simulate"])
def test_the_1khz_nodes_and_simulate_start_without_the_solvers(module):
    import subprocess
    import sys

    code = f"import sys, {module}; print(' '.join(m for m in {HEAVY!r} if m in sys.modules))"
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert loaded == [], f"{module} loads {loaded}"
