"""Hostile input against real node processes: floods of bad commands, malformed joint_states, a foreign /clock.

Each test starts the nodes, lets a hostile node (test/fixtures/hostile.py) do its worst, and checks
what a user would look at: the 1 kHz stream goes on at its rate without a gap, the motion stays the
offline simulation's, the rejections are counted, memory stays bounded, time never runs backwards.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy

from finger_tap.commands.bringup import node_processes
from finger_tap.model import default_plant
from finger_tap.optim import default_task
from finger_tap.ros.observer import Observer, compare_offline
from finger_tap.ros.processes import ProcessGroup, ros_environment, unique_domain_id

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
PARAMS = str(ROOT / "config" / "finger.yaml")
COEFFICIENTS = str(ROOT / "config" / "coefficients_6hz.yaml")
HOSTILE = str(ROOT / "test" / "fixtures" / "hostile.py")
_SALT = iter(range(2000, 3000))
#: Resident memory a flood may add to the simulator, bytes: the polled queue holds 2000 messages
#: (finger_tap.ros.qos.POLLED), 160 MB of 10000-value arrays, plus the middleware's own buffers.
MEMORY_BOUND = 300e6


@pytest.fixture
def loop(monkeypatch, tmp_path):
    domain = unique_domain_id(next(_SALT))
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    group = ProcessGroup(tmp_path / "logs", ros_environment(domain))
    rclpy.init()
    observer = Observer()
    try:
        yield group, observer
    finally:
        group.stop(signal.SIGKILL, grace=1.0)
        observer.close()
        rclpy.try_shutdown()


def start(group: ProcessGroup, observer: Observer, tmp_path: Path, **kwargs) -> None:
    nodes = {n.executable: n for n in node_processes(params_file=PARAMS, frequency=6.0, coefficients=COEFFICIENTS,
                                                     run_dir=str(tmp_path), listeners=1, **kwargs)}
    group.start_node(nodes["simulator"])
    assert observer.spin_until(lambda: observer.count_publishers("joint_states") > 0, 120)
    group.start_node(nodes["excitation_generator"])
    assert observer.spin_until(lambda: observer.simulated >= 1.0 or bool(group.exited()), 180), group.log("simulator")


def hostile(kind: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, HOSTILE, kind, *args], stdout=subprocess.PIPE, text=True,
                            env=ros_environment(int(os.environ["ROS_DOMAIN_ID"])), start_new_session=True)


def rss(pid: int) -> float:
    """Resident memory of a process, bytes."""
    line = next(line for line in Path(f"/proc/{pid}/status").read_text().splitlines() if line.startswith("VmRSS"))
    return float(line.split()[1]) * 1024


def wait_for(observer: Observer, proc: subprocess.Popen, key: str, timeout: float = 180) -> dict:
    """Spin the observer until the hostile process prints its ``key`` line."""
    lines: list[dict] = []
    deadline = time.monotonic() + timeout
    os.set_blocking(proc.stdout.fileno(), False)
    while not any(key in line for line in lines):
        assert time.monotonic() < deadline and proc.poll() in (None, 0), "hostile node did not report " + key
        observer.executor_.spin_once(timeout_sec=0.02)
        text = proc.stdout.readline()
        if text:
            lines.append(json.loads(text))
    return next(line for line in lines if key in line)


@pytest.mark.parametrize("kind", ["short", "nan", "range", "huge", "garbage", "foreign"])
def test_a_5khz_flood_of_bad_commands_leaves_the_loop_intact(loop, tmp_path, kind):
    group, observer = loop
    start(group, observer, tmp_path)
    simulator = group.processes["simulator"].pid
    before = rss(simulator)
    flood = hostile(kind, "--rate", "5000", "--duration", "3")
    wait_for(observer, flood, "matched")
    n0, wall0 = observer.received, time.monotonic()
    published = wait_for(observer, flood, "published")["published"]
    wall1, n1 = time.monotonic(), observer.received
    grown = rss(simulator) - before
    assert observer.spin_until(lambda: observer.received >= n1 + 500, 60)
    assert group.stop(signal.SIGINT)["simulator"] == 0
    log = group.log("simulator")
    stamps, theta, arrivals = observer.stamps, observer.theta, observer.arrivals
    # the stream went on at its rate (simulated time per wall time of arrival, within 1 %) and without a gap
    rate = (stamps[n1 - 1] - stamps[n0]) * 1e-9 / (arrivals[n1 - 1] - arrivals[n0])
    assert n1 - n0 > 1000 and abs(rate - 1.0) < 0.01, (n1 - n0, rate, wall1 - wall0)
    assert set(np.diff(stamps).tolist()) == {1_000_000}
    # no valid command displaced: none lost, none held; every bad one counted
    assert " 0 held for lack of commands, 0 lost in transport" in log, log
    counted = f"{published} from another publisher" if kind == "foreign" else \
        f"rejected {published} messages (muscle_excitation: {published})"
    assert counted in log, log
    # the motion is the offline simulation's, and memory stayed bounded
    playback = observer.schedule[0][1]
    agreement = compare_offline(default_plant(), default_task(), playback.excitation,
                                playback.start_state(default_task(), default_plant()), stamps, theta, 1_000_000)
    assert agreement.difference_rms < 0.5 and agreement.difference_max < 0.5, agreement
    assert grown < MEMORY_BOUND, f"simulator grew by {grown / 1e6:.0f} MB"


def test_malformed_joint_states_are_counted_and_the_observer_goes_on(loop, tmp_path):
    """A JointState with no position (any node may publish one) used to end the bring-up with an IndexError."""
    group, observer = loop
    start(group, observer, tmp_path)
    for kind in ("empty_joint", "nan_joint"):
        proc = hostile(kind, "--rate", "200", "--duration", "1")
        wait_for(observer, proc, "published")
    assert observer.spin_until(lambda: observer.rejections.total >= 400, 30), observer.rejections.counts
    assert observer.rejections.counts == {"joint_states": 400}
    n = observer.received
    assert observer.spin_until(lambda: observer.received > n + 200, 30)  # and it still takes the real ones


def test_a_backwards_clock_from_another_node_is_reported_and_time_never_runs_back(loop, tmp_path):
    """/clock published backwards at 100 Hz for 3 s by another node, during a lockstep run."""
    group, observer = loop
    start(group, observer, tmp_path, real_time_factor=0.0, publish_rate=100.0)
    proc = hostile("clock_backwards", "--rate", "100", "--duration", "3", "--subscribers", "2")
    wait_for(observer, proc, "published")
    reached = observer.simulated
    assert observer.spin_until(lambda: observer.simulated > reached + 5.0, 120), "the loop did not recover"
    group.stop(signal.SIGINT)
    assert "'/hostile_clock_backwards' also publishes /clock" in group.log("simulator")
    assert "time went backwards" in group.log("excitation_generator")
    assert np.all(np.diff(observer.stamps) > 0)
    desired = observer.desired[0]
    assert desired.size > 100 and np.all(np.diff(desired) > 0)
