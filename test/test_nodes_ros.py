"""The three nodes as real processes: signals, bad input, and a live parameter change (real rclpy)."""

from __future__ import annotations

import math
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from finger_tap import contract
from finger_tap.commands.bringup import node_processes
from finger_tap.model import default_plant, load_coefficients
from finger_tap.optim import default_task
from finger_tap.ros.observer import Observer
from finger_tap.ros.processes import ProcessGroup, ros_environment
from finger_tap.ros.qos import offered

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
PARAMS = str(ROOT / "config" / "finger.yaml")
COEFFICIENTS = str(ROOT / "config" / "coefficients_6hz.yaml")


#: A topic each node publishes once it is up (its imports done, its node created).
ADVERTISES = {"simulator": "joint_states", "excitation_generator": "muscle_excitation", "optimizer": "tracking_cost"}


def start(group: ProcessGroup, observer: Observer, tmp_path: Path, names: tuple[str, ...], **kwargs) -> None:
    """Start the bring-up's nodes named ``names``, the simulator first, once the observer sees it; return once
    every node is up (a signal sent to a node still importing tests start-up, not the stop)."""
    nodes = {n.executable: n for n in node_processes(params_file=PARAMS, frequency=6.0, run_dir=str(tmp_path),
                                                     **kwargs)}
    group.start_node(nodes["simulator"])
    assert observer.spin_until(lambda: observer.count_publishers("joint_states") > 0, 120)
    for name in names:
        group.start_node(nodes[name])
    assert observer.spin_until(lambda: all(observer.count_publishers(ADVERTISES[n]) > 0 for n in names)
                               or bool(group.exited()), 180), "not every node came up"


def wait_motion(observer: Observer, group: ProcessGroup, seconds: float, timeout: float = 180) -> None:
    """Spin until ``seconds`` more of simulated motion have been received."""
    target = observer.simulated + seconds
    assert observer.spin_until(lambda: observer.simulated >= target or bool(group.exited()), timeout), \
        f"only {observer.simulated:.3f} s of motion received"
    assert not group.exited(), group.exited()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_stops_every_node_with_status_0(loop, tmp_path, sig):
    group, observer = loop
    start(group, observer, tmp_path, ("excitation_generator", "optimizer"), coefficients=COEFFICIENTS)
    wait_motion(observer, group, 0.5)
    statuses = group.stop(sig)
    assert statuses == {"simulator": 0, "excitation_generator": 0, "optimizer": 0}, statuses
    for name in statuses:
        assert "Traceback" not in group.log(name), group.log(name)


def test_bad_messages_are_counted_and_do_not_stop_the_simulator(loop, tmp_path):
    group, observer = loop
    start(group, observer, tmp_path, ("excitation_generator",), coefficients=COEFFICIENTS)
    wait_motion(observer, group, 0.3)
    node = Node("bad_publisher")
    pub = node.create_publisher(Float64MultiArray, "muscle_excitation", offered(contract.MUSCLE_EXCITATION))
    assert observer.spin_until(lambda: pub.get_subscription_count() >= 1, 60)
    for data in ([0.1], [math.nan, 0.1], [0.1, 1.5], [-0.2, 0.1], [0.1, 0.2, 0.3]):
        msg = Float64MultiArray()
        msg.data = data
        pub.publish(msg)
    wait_motion(observer, group, 1.0)
    statuses = group.stop(signal.SIGINT)
    node.destroy_node()
    assert statuses["simulator"] == 0
    assert "rejected 5 messages (muscle_excitation: 5)" in group.log("simulator")
    stamps = np.diff(observer.stamps)
    assert np.all(stamps == 1_000_000), "joint_states every 1 ms throughout"
    assert "0 lost in transport" in group.log("simulator")


def _frequency(t: np.ndarray, theta: np.ndarray) -> float:
    """Dominant frequency of the angular velocity (the open loop drifts slowly in theta), Hz."""
    grid = np.arange(t[0], t[-1], 1e-3)
    omega = np.diff(np.interp(grid, t, theta)) / 1e-3
    spectrum = np.abs(np.fft.rfft((omega - omega.mean()) * np.hanning(omega.size), n=16 * omega.size))
    f = np.fft.rfftfreq(16 * omega.size, 1e-3)
    band = (f > 1.0) & (f < 20.0)
    return float(f[band][np.argmax(spectrum[band])])


def test_parameter_change_retunes_the_running_loop(loop, tmp_path):
    group, observer = loop
    start(group, observer, tmp_path, ("excitation_generator", "optimizer"), coefficients=COEFFICIENTS, quick=True)
    wait_motion(observer, group, 1.0)
    client = AsyncParameterClient(observer, "optimizer")
    assert client.wait_for_services(timeout_sec=60)
    future = client.set_parameters([Parameter("frequency", value=5.0)])  # = ros2 param set /optimizer frequency 5.0
    assert observer.spin_until(future.done, 60)
    assert future.result().results[0].successful
    assert observer.spin_until(lambda: any(p.excitation.frequency == 5.0 for _, p in observer.schedule), 600), \
        "the generator did not switch to a 5 Hz set"
    switch = next(p.set_origin_ns for _, p in observer.schedule if p.excitation.frequency == 5.0)
    wait_motion(observer, group, 2.5)
    t = (observer.stamps - observer.stamps[0]) * 1e-9
    theta = observer.theta
    switch = int(np.searchsorted(observer.stamps, switch))
    # the first second: open loop, the 3-cycle optimum drifts over the tens of seconds a solve takes
    before = _frequency(t[:1000], theta[:1000])
    after = _frequency(t[switch + 500:], theta[switch + 500:])  # from the next period boundary on
    assert abs(before - 6.0) < 0.2 and abs(after - 5.0) < 0.2, (before, after)
    assert load_coefficients(tmp_path / "coefficients.yaml").frequency == 5.0
    assert any(p.excitation.frequency == 6.0 for _, p in observer.schedule)  # the set the motion started with
    # the live cost, from the streams the optimizer takes on its own timer (open loop drifts: J2 is not small); a
    # fresh one, over the last 3 cycles of the 5 Hz set, well past its activation transient
    observer.cost = None
    assert observer.spin_until(lambda: observer.cost is not None, 30), "no tracking_cost"
    j1, j2, j = observer.cost
    assert 0.0 < j2 and j == pytest.approx(0.1 * j1 + 0.9 * j2), observer.cost
    # activation dynamics is driven by u alone: J1 is the offline J1 of the set's periodic activations
    five = load_coefficients(tmp_path / "coefficients.yaml")
    task = default_task().matching(five)
    offline = task.simulate(default_plant(), five, t_end=10 / 5.0)
    last = offline.t >= offline.t[-1] - 3 / 5.0
    assert j1 == pytest.approx(float(np.mean(np.sum(offline.activation[last] ** 2, axis=1))), rel=0.02), j1
    assert all(status == 0 for status in group.stop(signal.SIGINT).values())


@pytest.mark.parametrize("override, named", [
    ("finger.mass:=-1.0", "finger.mass"), ("finger.masss:=1.0", "finger.masss"), ("rate:=0.0", "rate"),
    ("desired_rate:=300.0", "desired_rate")])
def test_invalid_parameter_is_one_error_line_and_status_2(ros_domain, override, named):
    res = subprocess.run([sys.executable, "-m", "finger_tap.nodes", "excitation_generator", "--ros-args",
                          "--params-file", PARAMS, "-p", override], capture_output=True, text=True, timeout=120,
                         env=ros_environment())
    assert res.returncode == 2, res.stdout + res.stderr
    assert "Traceback" not in res.stderr and f"'{named}'" in res.stderr, res.stderr


def test_desired_joint_states_come_at_the_publish_rate(loop, tmp_path):
    """The bring-up's generator sends the reference at the simulator's publish_rate (100 Hz here)."""
    group, observer = loop
    start(group, observer, tmp_path, ("excitation_generator",), coefficients=COEFFICIENTS, publish_rate=100.0)
    enough = lambda: (observer.desired[0].size >= 30 and observer.stamps.size >= 30) or bool(group.exited())  # noqa: E731
    assert observer.spin_until(enough, 180), (observer.desired[0].size, observer.stamps.size)
    desired = observer.desired[0]
    assert set(np.diff(desired).tolist()) == {10_000_000}, np.diff(desired)
    assert set(np.diff(observer.stamps[1:]).tolist()) == {10_000_000}  # after the start sample, on the same grid
    both = observer.stamps[(observer.stamps >= desired[0]) & (observer.stamps <= desired[-1])]
    assert both.size >= 20 and set(both) <= set(desired), (  # the same stamps: one time line
        f"desired {desired[0]}..{desired[-1]} ns ({desired.size}), joint_states {observer.stamps[0]}.."
        f"{observer.stamps[-1]} ns ({observer.stamps.size})\n" + group.log("simulator")[-3000:]
        + group.log("excitation_generator")[-2000:])
    assert all(status == 0 for status in group.stop(signal.SIGINT).values())


def test_reset_restarts_from_the_initial_state(loop, tmp_path):
    group, observer = loop
    start(group, observer, tmp_path, ("excitation_generator",), coefficients=COEFFICIENTS)
    wait_motion(observer, group, 0.5)
    client = observer.create_client(Trigger, "/simulator/reset")
    assert client.wait_for_service(timeout_sec=60)
    future = client.call_async(Trigger.Request())
    assert observer.spin_until(future.done, 60) and future.result().success, future.result()
    wait_motion(observer, group, 0.2)
    restarted = lambda: group.log("simulator").count("motion starts") == 2 and observer.simulated > 1.5  # noqa: E731
    assert observer.spin_until(restarted, 60)
    starts = observer.stamps[observer.theta == 0.0]
    assert starts.size >= 2, "a joint_states with the initial theta = 0 after the reset"
    assert all(observer.schedule[0][1].on_boundary(int(s)) for s in starts)  # each a start, at a period boundary


def test_newer_request_supersedes_a_running_solve(loop, tmp_path):
    group, observer = loop
    start(group, observer, tmp_path, ("excitation_generator", "optimizer"), coefficients=COEFFICIENTS, quick=True)
    wait_motion(observer, group, 0.2)
    client = AsyncParameterClient(observer, "optimizer")
    assert client.wait_for_services(timeout_sec=60)
    for frequency in (5.0, 4.0):
        future = client.set_parameters([Parameter("frequency", value=frequency)])
        assert observer.spin_until(future.done, 60) and future.result().results[0].successful
    assert observer.spin_until(lambda: len(observer.schedule) > 1, 600)
    # sets are played in request order, so a 5 Hz one that escaped the cancel would have come first
    assert [p.excitation.frequency for _, p in observer.schedule] == [6.0, 4.0]
    assert "solve for 5 Hz superseded" in group.log("optimizer")
