"""The finger's URDF (issue 10 item 7): the model's own numbers, installed, published on robot_description (latched)
by the simulator, and what the Rerun views load and turn: headless screenshots at two angles show the finger at
those angles, framed in the 3D view."""

from __future__ import annotations

import ast
import math
import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from fixtures.native_viewer import screenshot

from finger_tap.io.rerun_views import SEGMENT_COLOR, save_rrd
from finger_tap.io.runs import RunData
from finger_tap.io.urdf import urdf_path, urdf_text
from finger_tap.model import default_plant

ROOT = Path(__file__).resolve().parents[1]
ARTIFACTS = ROOT / "test-artifacts"


def test_the_urdf_is_the_model_finger():
    robot = ET.parse(urdf_path()).getroot()
    links = {link.get("name"): link for link in robot.findall("link")}
    [joint] = robot.findall("joint")
    assert joint.get("name") == "mcp" and joint.get("type") == "revolute"
    assert joint.find("parent").get("link") == "metacarpal" and joint.find("child").get("link") == "proximal_phalanx"
    assert set(links) == {"metacarpal", "proximal_phalanx"}  # the metacarpal is the fixed base (the root)
    # flexion (theta > 0) turns the tip (+x) down: rotation about +y
    assert [float(v) for v in joint.find("axis").get("xyz").split()] == [0, 1, 0]
    limit = joint.find("limit")
    assert float(limit.get("lower")) < 0 < float(limit.get("upper"))
    finger = default_plant().finger
    inertial = links["proximal_phalanx"].find("inertial")
    mass = float(inertial.find("mass").get("value"))
    com = float(inertial.find("origin").get("xyz").split()[0])
    iyy = float(inertial.find("inertia").get("iyy"))
    assert mass == pytest.approx(finger.mass) and com == pytest.approx(finger.com_distance)
    assert iyy + mass * com**2 == pytest.approx(finger.inertia, rel=1e-3)  # about the joint, parallel axis
    for link in links.values():
        assert link.find("visual/geometry") is not None


def test_the_urdf_is_installed_with_the_package():
    setup = ast.parse((ROOT / "setup.py").read_text())
    data = next(ast.unparse(node.value) for node in ast.walk(setup)
                if isinstance(node, ast.keyword) and node.arg == "data_files")
    assert "share/{PACKAGE}/urdf" in data and "urdf/*.urdf" in data


def test_rerun_turns_the_joint_about_y():
    import rerun as rr

    joint = rr.urdf.UrdfTree.from_file_path(urdf_path()).get_joint_by_name("mcp")
    transform = joint.compute_transform(0.5, clamp=False)
    quaternion = np.asarray(transform.quaternion.pa_array.to_pylist()[0], dtype=float)  # x, y, z, w
    np.testing.assert_allclose(quaternion, [0, math.sin(0.25), 0, math.cos(0.25)], atol=1e-6)


@pytest.mark.ros
@pytest.mark.slow
def test_the_simulator_publishes_robot_description_latched(tmp_path, ros_domain):
    """A subscriber that joins after the simulator started still gets the URDF (transient local)."""
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String
    from test_recorder import private_environment

    env = private_environment(tmp_path, ros_domain)
    simulator = subprocess.Popen(
        [sys.executable, "-m", "finger_tap.nodes", "simulator", "--ros-args", "-p", "real_time_factor:=1.0"], env=env,
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        node = rclpy.create_node("urdf_witness", context=context)
        got: list[str] = []
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(String, "robot_description", lambda m: got.append(m.data), qos)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + 120
        while not got:
            assert time.monotonic() < deadline and simulator.poll() is None, "no robot_description"
            executor.spin_once(timeout_sec=0.1)
        assert got[0] == urdf_text()
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        if simulator.poll() is None:
            os.killpg(simulator.pid, signal.SIGINT)
        simulator.communicate(timeout=60)


# --------------------------------------------------------------------------- screenshots

#: The 3D view in the native viewer at 1600 x 1000 (fractions of the image): the left third, below the top bar and its
#: title, above the time bar.
VIEW = (0.065, 0.965, 0.005, 0.33)


def still(theta: float) -> RunData:
    """One second with the finger held at ``theta``."""
    t = np.linspace(0.0, 1.0, 101)
    a = np.tile([0.6, 0.05], (t.size, 1))
    return RunData(t=t, theta=np.full(t.size, theta), t_desired=t, theta_desired=np.full(t.size, theta), t_muscle=t,
                   excitation=a, activation=a, fiber_velocity=np.zeros_like(a), tendon_force=a)


def segment_pixels(png: Path) -> tuple[np.ndarray, tuple[int, int, int, int]]:
    """(row, col) of the pixels in the segment's colour inside the 3D view; the view's (top, bottom, left, right)."""
    import matplotlib.image

    rgb = (matplotlib.image.imread(png)[..., :3] * 255).astype(int)
    h, w, _ = rgb.shape
    top, bottom, left, right = int(VIEW[0] * h), int(VIEW[1] * h), int(VIEW[2] * w), int(VIEW[3] * w)
    view = rgb[top:bottom, left:right]
    near = np.abs(view - np.array(SEGMENT_COLOR)).max(axis=-1) < 30
    return np.argwhere(near), (top, bottom, left, right)


def muscles_drawn(png: Path) -> bool:
    """Whether the muscle lines (saturated blue and red, logged with the joint angles) are in the 3D view: the data is
    in, not only the static URDF at its rest pose."""
    import matplotlib.image

    rgb = (matplotlib.image.imread(png)[..., :3] * 255).astype(int)
    h, w, _ = rgb.shape
    view = rgb[int(VIEW[0] * h):int(VIEW[1] * h), int(VIEW[2] * w):int(VIEW[3] * w)]
    return int(((view.max(axis=-1) - view.min(axis=-1)) > 120).sum()) > 200


def drawn_angle(pixels: np.ndarray) -> float:
    """Angle (rad) of the segment's main axis in the image, x right and y down: theta itself for a view from -y."""
    centred = pixels - pixels.mean(axis=0)
    _, _, vt = np.linalg.svd(centred.astype(float), full_matrices=False)
    dy, dx = vt[0]
    angle = math.atan2(dy, dx)
    return (angle + math.pi / 2) % math.pi - math.pi / 2  # an axis: defined up to half a turn


@pytest.mark.slow
def test_screenshots_show_the_finger_at_two_angles_framed_in_view(tmp_path):
    ARTIFACTS.mkdir(exist_ok=True)
    angles = {}
    for name, theta in (("extended", -0.4), ("flexed", 1.2)):
        rrd = save_rrd(still(theta), tmp_path / f"{name}.rrd")
        png = screenshot(str(rrd), ARTIFACTS / f"finger_{name}.png", muscles_drawn)
        pixels, (top, bottom, left, right) = segment_pixels(png)
        assert pixels.shape[0] > 200, f"{name}: no finger in the 3D view"
        rows, cols = pixels[:, 0], pixels[:, 1]
        margin_r, margin_c = 0.05 * (bottom - top), 0.05 * (right - left)
        assert rows.min() > margin_r and rows.max() < bottom - top - margin_r, f"{name}: not framed vertically"
        assert cols.min() > margin_c and cols.max() < right - left - margin_c, f"{name}: not framed horizontally"
        angles[name] = drawn_angle(pixels)
        assert angles[name] == pytest.approx(theta, abs=math.radians(6)), (name, math.degrees(angles[name]))
    assert abs(angles["flexed"] - angles["extended"]) > 1.0
