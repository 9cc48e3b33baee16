"""`colcon build` of the package, as a ROS user does it, and what `ros2 run` needs from the install."""

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
COLCON = Path(sys.executable).parent / "colcon"


def console_scripts() -> list[str]:
    """Executable names declared in setup.py's CONSOLE_SCRIPTS."""
    tree = ast.parse((ROOT / "setup.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "CONSOLE_SCRIPTS" for t in node.targets):
            return [entry.split("=")[0].strip() for entry in ast.literal_eval(node.value)]
    raise AssertionError("setup.py has no CONSOLE_SCRIPTS list")


@pytest.fixture(scope="module")
def install(tmp_path_factory) -> Path:
    if not COLCON.exists():
        pytest.fail(f"colcon is a test dependency (colcon-common-extensions) but {COLCON} is missing")
    ws = tmp_path_factory.mktemp("ws")
    shutil.copytree(ROOT, ws / "src" / "finger_tap", ignore=shutil.ignore_patterns(
        ".venv", ".git", "build", "install", "log", "results", "runs", "__pycache__", "*.egg-info", "test-artifacts"))
    env = {k: v for k, v in os.environ.items() if not k.startswith(("AMENT_", "COLCON_"))}
    res = subprocess.run([str(COLCON), "build", "--base-paths", "src"], cwd=ws, env=env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    return ws / "install"


def test_ament_index_resolves_the_package(install):
    prefix = install / "finger_tap"
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "finger_tap").is_file()
    code = ("from ament_index_python.packages import get_package_share_directory as g; "
            "print(g('finger_tap'))")
    res = subprocess.run([sys.executable, "-c", code], env={**os.environ, "AMENT_PREFIX_PATH": str(prefix)},
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    share = Path(res.stdout.strip())
    assert share == prefix / "share" / "finger_tap"
    assert (share / "package.xml").is_file()
    assert (share / "config" / "finger.yaml").is_file()
    assert list((share / "launch").glob("*.launch.py")), "launch files are installed"


def test_every_executable_is_where_ros2_run_looks(install):
    names = console_scripts()
    assert "finger-tap" in names
    for name in names:
        exe = install / "finger_tap" / "lib" / "finger_tap" / name
        assert exe.is_file() and os.access(exe, os.X_OK), f"{exe} missing or not executable"


def test_installed_cli_runs_from_the_install_space(install, tmp_path):
    prefix = install / "finger_tap"
    site = next(prefix.glob("lib/python3*/site-packages"))
    env = {**os.environ, "AMENT_PREFIX_PATH": str(prefix), "PYTHONPATH": str(site)}
    res = subprocess.run([str(prefix / "lib" / "finger_tap" / "finger-tap"), "simulate", "--coefficients",
                          str(ROOT / "test" / "data" / "coefficients_2hz.yaml"), "--t-end", "0.1",
                          "--out", str(tmp_path / "t.csv")], env=env, cwd=tmp_path,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "J  =" in res.stdout
