"""The recorder node in real processes: round trip, SIGINT/SIGTERM finalize, SIGKILL leaves readable chunks."""

from __future__ import annotations

import ast
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from fixtures.rosbags_check import check_recording
from fixtures.synthetic import trajectory
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader, ReaderError

from finger_tap.io.mcap_bag import read_bag
from finger_tap.ros.processes import ros_environment

pytestmark = [pytest.mark.ros, pytest.mark.slow]

def private_environment(tmp_path: Path, domain: int) -> dict[str, str]:
    """Environment of the leased DDS domain ``domain`` (the ``ros_domain`` fixture's) on localhost, Rerun's
    settings under ``tmp_path``."""
    return ros_environment(domain, dict(os.environ, XDG_CONFIG_HOME=str(tmp_path / "xdg"),
                                        XDG_DATA_HOME=str(tmp_path / "xdg")))


@pytest.fixture
def env(tmp_path, ros_domain) -> dict[str, str]:
    """The test's leased DDS domain on localhost."""
    return private_environment(tmp_path, ros_domain)


@contextmanager
def process(args: list[str], env: dict[str, str]) -> Iterator[subprocess.Popen]:
    """A child in its own process group, always ended (SIGKILL to the group if still alive)."""
    proc = subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=30)


def recorder(output: Path, *params: str) -> list[str]:
    ros_params = [arg for p in (f"output:={output}", *params) for arg in ("-p", p)]
    return [sys.executable, "-m", "finger_tap.nodes.recorder", "--ros-args", *ros_params]


def publisher(duration: float, *extra: str) -> list[str]:
    return [sys.executable, str(Path(__file__).parent / "fixtures" / "synthetic.py"), "--rate", "1000", "--duration",
            str(duration), *extra]


def published(proc: subprocess.Popen) -> dict[str, int]:
    """Wait for the synthetic publisher (it waits for the recorder to match) and parse its counts."""
    out, _ = proc.communicate(timeout=180)
    assert proc.returncode == 0, out
    return json.loads(out.strip().splitlines()[-1])["published"]


def stop(proc: subprocess.Popen, sig: signal.Signals) -> str:
    proc.send_signal(sig)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0, out
    return out


def test_round_trip_under_sim_time(tmp_path, env):
    """Every published message is recorded once, decodes with mcap_ros2 to the published values,
    with monotonic stamps and log times on the simulation clock."""
    path = tmp_path / "run.mcap"
    with process(recorder(path, "use_sim_time:=true"), env) as rec, process(publisher(2.0), env) as pub:
        counts = published(pub)
        log = stop(rec, signal.SIGINT)
    traj, _ = trajectory(1000.0, 2.0)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        stats = reader.get_summary().statistics
        decoded = [(c.topic, m.log_time, d) for _, c, m, d in reader.iter_decoded_messages(log_time_order=False)]
    written = {topic.lstrip("/") if topic != "/clock" else topic: n for topic, n in
               ((c.topic, stats.channel_message_counts[c.id]) for c in reader.get_summary().channels.values())}
    assert written == counts, log
    assert check_recording(path) == {f"/{t}" if t != "/clock" else t: n for t, n in counts.items()}
    joints = [(t, d) for topic, t, d in decoded if topic == "/joint_states"]
    np.testing.assert_array_equal([d.position[0] for _, d in joints], traj.theta)
    np.testing.assert_array_equal([d.effort[0] for _, d in joints], traj.muscle_torque)
    stamps = np.array([d.header.stamp.sec * 10**9 + d.header.stamp.nanosec for _, d in joints])
    log_times = np.array([t for t, _ in joints])
    assert np.all(np.diff(stamps) > 0) and np.all(np.diff(log_times) >= 0)
    # log time = receive time on the node's clock, i.e. the latest /clock: near the stamp (the wall clock would be
    # 1.8e9 s away); how near depends on the scheduling of a loaded machine (p99 0.073 s at load 4), so the median
    lag = (log_times - stamps) * 1e-9
    assert np.median(np.abs(lag)) < 0.05 and np.abs(lag).max() < 1.0, (lag.min(), np.median(lag), lag.max())
    muscles = np.array([d.data for topic, _, d in decoded if topic == "/muscle_states"]).reshape(-1, 2, 5)
    np.testing.assert_array_equal(muscles[:, :, 1], traj.activation)


def wait_matched(pub: subprocess.Popen) -> None:
    """Read the publisher's output until it reports its subscriptions matched."""
    assert pub.stdout is not None
    for line in pub.stdout:
        if '"matched"' in line:
            return
    raise AssertionError("publisher ended before matching")


def test_sigterm_mid_recording_finalizes_and_topic_list_is_honoured(tmp_path, env):
    path = tmp_path / "run.mcap"
    with process(recorder(path, "topics:=['joint_states', 'muscle_states']"), env) as rec, \
            process(publisher(5.0, "--topics", "joint_states", "muscle_states", "muscle_excitation",
                              "--match", "joint_states", "muscle_states"), env) as pub:
        wait_matched(pub)
        assert pub.poll() is None
        stop(rec, signal.SIGTERM)
        assert pub.poll() is None, "SIGTERM came after the publisher had finished"
    bag = read_bag(path)
    assert bag.complete
    assert check_recording(path) == bag.counts()
    assert set(bag.topics) == {"/joint_states", "/muscle_states"}
    meta = bag.rosbag2_metadata()
    assert {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]} == \
        bag.counts()


def test_sigkill_leaves_complete_chunks_readable(tmp_path, env):
    path = tmp_path / "killed.mcap"
    with process(recorder(path, "chunk_size:=8192"), env) as rec, process(publisher(4.0), env) as pub:
        deadline = time.monotonic() + 120
        while not path.exists() or path.stat().st_size < 60_000:
            assert time.monotonic() < deadline and rec.poll() is None, "recorder wrote nothing"
            time.sleep(0.05)
        os.killpg(rec.pid, signal.SIGKILL)
        rec.wait(timeout=30)
        published(pub)
    with open(path, "rb") as f, pytest.raises(Exception):  # noqa: B017 - no footer/summary: any mcap error
        make_reader(f).get_summary()
    with pytest.raises(ReaderError, match="magic"):  # no footer: rosbags (like rosbag2) needs a finished file
        Reader(path).open()
    bag = read_bag(path)
    assert not bag.complete and bag.rosbag2_metadata() is None
    theta = bag.topics["/joint_states"].columns(["position[0]"])["position[0]"]
    traj, _ = trajectory(1000.0, 4.0)
    assert 100 < theta.size < traj.t.size
    np.testing.assert_array_equal(theta, traj.theta[:theta.size])


def test_recorder_is_a_console_script():
    """``ros2 run finger_tap recorder`` needs the entry point in setup.py's CONSOLE_SCRIPTS."""
    setup = ast.parse((Path(__file__).parents[1] / "setup.py").read_text())
    scripts = next(ast.literal_eval(node.value) for node in ast.walk(setup)
                   if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "CONSOLE_SCRIPTS")
    assert "recorder = finger_tap.nodes.recorder:main" in scripts
