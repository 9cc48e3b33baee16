"""Node parameters describe themselves, through the parameter services ``ros2 param describe`` uses (real rclpy)."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest
import rclpy
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from finger_tap.model.plant import PLANT_SCHEMA
from finger_tap.optim.task import TASK_SCHEMA
from finger_tap.ros.processes import NodeProcess, ProcessGroup, ros_environment

pytestmark = [pytest.mark.ros, pytest.mark.usefixtures("ros_domain")]  # every node on a leased domain

ROOT = Path(__file__).resolve().parents[1]
PARAMS = str(ROOT / "config" / "finger.yaml")


@pytest.fixture
def simulator(ros_domain, tmp_path):
    """A simulator node process and a parameter client of it, on the test's leased domain."""
    rclpy.init()
    node = rclpy.create_node("describe_client")
    group = ProcessGroup(tmp_path, ros_environment())
    try:
        group.start_node(NodeProcess("simulator", {"publish_rate": 500.0}, PARAMS))
        client = AsyncParameterClient(node, "simulator")
        assert client.wait_for_services(timeout_sec=120), group.log("simulator")
        yield node, client, group
    finally:
        group.stop(signal.SIGINT)
        node.destroy_node()
        rclpy.try_shutdown()


def _call(node, future):
    rclpy.spin_until_future_complete(node, future, timeout_sec=60)
    assert future.done()
    return future.result()


def test_every_model_parameter_has_its_own_descriptor(simulator):
    node, client, _ = simulator
    names = ["finger.inertia", "simulation.time_step", "task.cycles", "flexor.max_isometric_force"]
    descriptors = _call(node, client.describe_parameters(names)).descriptors
    assert [d.name for d in descriptors] == names  # one descriptor each (a shared one took the last name)
    inertia, step, cycles, force = descriptors
    assert inertia.type == ParameterType.PARAMETER_DOUBLE and inertia.read_only
    assert "kg m^2" in inertia.description and "Shourijeh" in inertia.description
    low = inertia.floating_point_range[0]
    assert low.from_value == PLANT_SCHEMA["finger.inertia"].low and low.to_value > 1e300  # (0, inf]: the largest float
    assert step.floating_point_range[0].to_value == PLANT_SCHEMA["simulation.time_step"].high
    assert cycles.type == ParameterType.PARAMETER_INTEGER  # an integer, not a double
    spec = TASK_SCHEMA["task.cycles"]
    assert (cycles.integer_range[0].from_value, cycles.integer_range[0].to_value) == (spec.low, spec.high)
    assert "(0, inf] N" in force.additional_constraints


def test_node_parameters_carry_unit_and_range_and_read_only_ones_refuse_a_set(simulator):
    node, client, _ = simulator
    rate, rtf = _call(node, client.describe_parameters(["publish_rate", "real_time_factor"])).descriptors
    assert "[Hz]" in rate.description and rate.read_only
    assert rtf.floating_point_range[0].to_value == 1000.0
    values = _call(node, client.get_parameters(["publish_rate", "task.cycles"])).values
    assert values[0].double_value == 500.0 and values[1].integer_value == 3
    result = _call(node, client.set_parameters([Parameter("finger.inertia", value=1e-3)])).results[0]
    assert not result.successful and "read-only" in result.reason


def _node(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "finger_tap.nodes", "simulator", "--ros-args", *args],
                          capture_output=True, text=True, timeout=120, cwd=cwd,
                          env=ros_environment())


def test_a_params_file_that_is_not_there_is_one_error_line(tmp_path):
    """The README's relative config/finger.yaml from a folder without it (the colcon workspace root)."""
    res = _node("--params-file", "config/finger.yaml", cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "no such file" in lines[0] and "share/finger_tap/config/finger.yaml" in lines[0], lines
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters: [\n")
    res = _node("--params-file", str(bad))
    assert res.returncode == 2 and "malformed YAML" in res.stderr and "Traceback" not in res.stderr, res.stderr


@pytest.mark.parametrize("override, message", [
    ("finger.masss:=1.0", "unknown parameter 'finger.masss'"),
    ("task.cycles:=0", "'task.cycles' must be an integer in [1, 1000]"),
    ("real_time_factor:=5.0", "'real_time_factor' other than 1 needs 'publish_clock'"),
    ("publish_rate:=300.0", "'publish_rate' must divide 'command_rate'"),
    ("publish_rate:='fast'", "'publish_rate' must be a float"),
])
def test_a_bad_parameter_is_one_error_line_and_status_2(override, message):
    res = _node("--params-file", PARAMS, "-p", override)
    assert res.returncode == 2, res.stdout + res.stderr
    assert "Traceback" not in res.stderr and message in res.stderr, res.stderr


def test_a_node_starts_with_no_ros_arguments_at_all():
    """``ros2 run finger_tap simulator`` with nothing after it: the defaults, no error (then SIGINT)."""
    proc = subprocess.Popen([sys.executable, "-m", "finger_tap.nodes", "simulator"], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=ros_environment(),
                            start_new_session=True)
    try:
        for line in proc.stdout:
            if "real_time_factor 1" in line:  # up: its parameters declared, its publishers made
                break
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
