"""Rerun views: running cost, .rrd files that ``rerun rrd verify`` accepts, Rerun's own MCAP import,
the live stream, replay servers on 127.0.0.1, and a headless screenshot showing plotted lines."""

from __future__ import annotations

import math
import os
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from fixtures.rosbags_check import check_recording
from fixtures.synthetic import ALL_TOPICS, REPLAN_EVERY, Samples, trajectory, write_bag
from test_recorder import private_environment, process, published, publisher, recorder, stop

from finger_tap.io.mcap_bag import read_bag
from finger_tap.io.rerun_views import PLOTS, LiveStream, recording
from finger_tap.io.runs import run_from_topics, running_cost
from finger_tap.model import default_plant, load_coefficients
from finger_tap.optim import default_task

ROOT = Path(__file__).resolve().parents[1]
RERUN = str(Path(sys.executable).with_name("rerun"))
ARTIFACTS = ROOT / "test-artifacts"


@pytest.fixture(autouse=True)
def rerun_home(tmp_path, monkeypatch):
    """Rerun writes analytics settings under $HOME: keep them in the test's temp dir."""
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))


@pytest.fixture(scope="module")
def bag_path(tmp_path_factory) -> Path:
    traj, task = trajectory(rate=1000.0, duration=2.0)
    path = tmp_path_factory.mktemp("bag") / "run.mcap"
    write_bag(path, Samples(traj, task, topics=ALL_TOPICS), chunk_size=64 * 1024)  # a closed loop's, re-plans too
    check_recording(path)
    return path


def rerun(*args: str, timeout: float = 120) -> str:
    out = subprocess.run([RERUN, *args], capture_output=True, text=True, timeout=timeout, env=os.environ)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout + out.stderr


def verify(rrd: Path) -> None:
    assert "verified without error" in rerun("rrd", "verify", str(rrd))


def rows_per_entity(rrd: Path) -> Counter[str]:
    """Rows of data (scalars, 3D line strips) logged per entity, from ``rerun rrd print``."""
    rows: Counter[str] = Counter()
    for m in re.finditer(r"with ([\d ,]+) rows? \([^)]*\) - (\S+) - data columns: \[([^\]]*)\]",
                         rerun("rrd", "print", str(rrd))):
        if "Scalars:scalars" in m.group(3) or "LineStrips3D:strips" in m.group(3):
            rows[m.group(2)] += int(re.sub(r"[ ,]", "", m.group(1)))
    return rows


def scalars(rrd: Path, entity: str) -> np.ndarray:
    """The values logged on ``entity`` at a time (the Scalars; not the static series styles), in logging order,
    read back from ``rerun rrd print -vvv``."""
    values: list[float] = []
    inside = False
    for line in rerun("rrd", "print", "-vvv", str(rrd)).splitlines():
        if line.startswith("Chunk("):
            inside = line.rstrip().endswith(f"- {entity} -")
        elif inside and (m := re.search(r"┆[^┆\[]+┆ \[([-+\d.eE]+)\]\s+[│┆]", line)):  # a time, then the value
            values.append(float(m.group(1)))
    return np.array(values)


def finger_tap(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "finger_tap.cli", *args], capture_output=True, text=True,
                          timeout=300, env=os.environ)


def test_running_cost_ends_at_the_trajectory_cost():
    excitation = load_coefficients(ROOT / "config" / "example_coefficients.yaml")
    task = default_task().matching(excitation)
    traj = task.simulate(default_plant(), excitation)
    np.testing.assert_allclose(running_cost(traj, task)[-1],
                               [traj.effort, traj.tracking, task.cost(traj.effort, traj.tracking)], rtol=1e-12)


def test_replay_save_verifies_and_holds_every_sample(bag_path, tmp_path):
    rrd = tmp_path / "replay.rrd"
    result = finger_tap("replay", str(bag_path), "--save", str(rrd))
    assert result.returncode == 0, result.stderr
    verify(rrd)
    rows = rows_per_entity(rrd)
    samples = 2001
    for entity in ("/plots/angle/theta", "/plots/angle/theta_d", "/plots/flexor/a", "/plots/extensor/u",
                   "/plots/force/flexor", "/plots/fiber_velocity/extensor", "/finger/segment", "/finger/flexor"):
        assert rows[entity] == samples, entity
    assert rows["/plots/cost/J"] == 21
    # the values are the recorded samples' (the bag holds this offline simulation)
    traj, task = trajectory(rate=1000.0, duration=2.0)
    np.testing.assert_allclose(scalars(rrd, "/plots/angle/theta"), traj.theta, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(scalars(rrd, "/plots/flexor/a"), traj.activation[:, 0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(scalars(rrd, "/plots/cost/J")[-1], running_cost(traj, task)[-1][2], rtol=1e-6)


def test_a_closed_loop_recording_shows_each_re_plans_wall_time_and_predicted_cost(bag_path, tmp_path):
    samples = Samples(*trajectory(rate=1000.0, duration=2.0), topics=ALL_TOPICS)  # what bag_path holds
    rrd = tmp_path / "closed_loop.rrd"
    result = finger_tap("replay", str(bag_path), "--save", str(rrd))
    assert result.returncode == 0, result.stderr
    verify(rrd)
    sent = np.array([samples.replan(i) for i in range(0, len(samples), REPLAN_EVERY)])
    np.testing.assert_allclose(scalars(rrd, "/plots/replan/wall_time"), sent[:, 0] * 1e3, rtol=1e-12)
    np.testing.assert_allclose(scalars(rrd, "/plots/replan_cost/J"), sent[:, 1], rtol=1e-12)
    np.testing.assert_allclose(scalars(rrd, "/plots/replan_cost/previous_J"), sent[:, 2], rtol=1e-12)
    assert {"/plots/replan", "/plots/replan_cost"} <= {origin for origin, _ in PLOTS}


def test_simulate_rrd_verifies(tmp_path):
    rrd = tmp_path / "sim.rrd"
    result = finger_tap("simulate", "--coefficients", str(ROOT / "config" / "example_coefficients.yaml"),
                        "--out", str(tmp_path / "sim.csv"), "--rrd", str(rrd))
    assert result.returncode == 0, result.stderr
    verify(rrd)
    theta = np.loadtxt(tmp_path / "sim.csv", delimiter=",", skiprows=1, usecols=1)  # rad, as plotted
    np.testing.assert_allclose(scalars(rrd, "/plots/angle/theta"), theta, rtol=1e-9, atol=1e-9)


def test_replay_of_a_killed_recording(bag_path, tmp_path):
    truncated = tmp_path / "killed.mcap"
    truncated.write_bytes(bag_path.read_bytes()[: bag_path.stat().st_size // 2])
    rrd = tmp_path / "killed.rrd"
    result = finger_tap("replay", str(truncated), "--save", str(rrd))
    assert result.returncode == 0 and "file ends early" in result.stdout, result.stderr
    verify(rrd)
    assert 0 < rows_per_entity(rrd)["/plots/angle/theta"] < 2001


def test_replay_rejects_missing_file(tmp_path):
    result = finger_tap("replay", str(tmp_path / "nope.mcap"), "--save", str(tmp_path / "x.rrd"))
    assert result.returncode == 2 and "no such file" in result.stderr


def test_rerun_mcap_convert_gives_joint_state_scalars(bag_path, tmp_path):
    """Rerun's own MCAP import (``rerun FILE.mcap`` / ``rerun mcap convert``) plots joint_states."""
    rrd = tmp_path / "converted.rrd"
    rerun("mcap", "convert", str(bag_path), "-o", str(rrd))
    verify(rrd)
    printed = rerun("rrd", "print", str(rrd))
    assert re.search(r"- /joint_states/position - data columns: \[Scalars:scalars", printed)
    theta = trajectory(rate=1000.0, duration=2.0)[0].theta
    np.testing.assert_array_equal(scalars(rrd, "/joint_states/position"), theta)  # rad, as published


def test_live_stream_batches_equal_one_replay(bag_path, tmp_path):
    """The live path (batches of received messages) logs the same samples as a replay."""
    bag = read_bag(bag_path)
    rec = recording("live")
    memory = rec.memory_recording()
    live = LiveStream(rec)
    for topic in bag.topics.values():
        live.add_topic(topic.name, topic.type_name)
    merged = sorted((t, topic.name, p) for topic in bag.topics.values() for t, p in zip(topic.log_times,
                                                                                         topic.payloads, strict=True))
    for k, (log_time, name, payload) in enumerate(merged):
        live.push(name, payload, log_time)
        if k % 997 == 0:
            live.flush()
    live.flush()
    rec.flush()
    rrd = tmp_path / "live.rrd"
    rrd.write_bytes(memory.drain_as_bytes())
    verify(rrd)
    whole = run_from_topics(bag.topics)
    np.testing.assert_array_equal(scalars(rrd, "/plots/angle/theta"), whole.theta)
    assert scalars(rrd, "/plots/flexor/a").size == whole.t_muscle.size


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def listening_addresses(pid: int) -> set[str]:
    """Local addresses of the TCP sockets process ``pid`` listens on (from ``ss``)."""
    out = subprocess.run(["ss", "-ltnpH"], capture_output=True, text=True, check=True).stdout
    return {line.split()[3].rsplit(":", 1)[0] for line in out.splitlines() if f"pid={pid}," in line}


@pytest.mark.slow
def test_serve_web_binds_localhost_and_stops_on_ctrl_c(bag_path):
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "finger_tap.cli", "replay", str(bag_path), "--serve-web",
                             "--port", str(port)], env=os.environ, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2) as page:
                    assert page.status == 200
                    break
            except OSError:
                assert time.monotonic() < deadline and proc.poll() is None, "web viewer never answered"
                time.sleep(0.2)
        group = [int(p) for p in subprocess.run(["pgrep", "-g", str(proc.pid)], capture_output=True,
                                                text=True).stdout.split()]
        assert set().union(*(listening_addresses(pid) for pid in group)) == {"127.0.0.1"}
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(timeout=30)
        deadline = time.monotonic() + 30
        while subprocess.run(["pgrep", "-g", str(proc.pid)], capture_output=True).returncode == 0:
            assert time.monotonic() < deadline, "viewer still running after Ctrl-C"
            time.sleep(0.1)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=30)


# --------------------------------------------------------------------------- screenshot

#: Layout of blueprint() at any window size (fractions of the image): 3D view on the left third,
#: the plot grid (2 columns, as many rows as PLOTS need) on the right two thirds, between the top bar and the time bar.
TOP, BOTTOM, SPLIT = 0.036, 0.972, 1 / 3


def regions(width: int, height: int) -> dict[str, tuple[slice, slice]]:
    """(rows, cols) pixel slices of the inside of each view, margins (titles, axes) left out."""
    out = {"finger": (slice(int(height * (TOP + 0.05)), int(height * (BOTTOM - 0.05))),
                      slice(int(width * 0.02), int(width * (SPLIT - 0.02))))}
    cell_w, cell_h = (1 - SPLIT) / 2, (BOTTOM - TOP) / math.ceil(len(PLOTS) / 2)
    for k, (origin, _) in enumerate(PLOTS):
        row, col = divmod(k, 2)
        x0, y0 = SPLIT + col * cell_w, TOP + row * cell_h
        out[origin] = (slice(int(height * (y0 + 0.15 * cell_h)), int(height * (y0 + 0.9 * cell_h))),
                       slice(int(width * (x0 + 0.1 * cell_w)), int(width * (x0 + 0.95 * cell_w))))
    return out


def line_shares(png: Path) -> dict[str, float]:
    """Share of saturated (plotted-line coloured) pixels in each view; grids, text and background are grey."""
    import matplotlib.image

    rgb = (matplotlib.image.imread(png)[..., :3] * 255).astype(int)
    saturated = (rgb.max(axis=-1) - rgb.min(axis=-1)) > 50
    return {name: float(saturated[r, c].mean()) for name, (r, c) in regions(rgb.shape[1], rgb.shape[0]).items()}


def screenshot(source: str, png: Path, timeout: float = 240.0) -> dict[str, float]:
    """Open ``source`` (an .rrd path or a gRPC URL) in Rerun's native viewer, headless on Mesa's software
    Vulkan (lavapipe), bound to 127.0.0.1; returns the line shares of the last screenshot, kept at ``png``.

    Views fill in a few frames after the data has arrived, so screenshots are taken (through the
    viewer's control API) until every view shows lines or ``timeout`` s pass.
    """
    from rerun.experimental import ViewerClient

    port = free_port()
    env = dict(os.environ, WGPU_BACKEND="vulkan", RUST_LOG="error")
    viewer = subprocess.Popen([RERUN, "--headless", "--bind", "127.0.0.1", "--port", str(port),
                               "--window-size", "1600x1000"], env=env, start_new_session=True,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + timeout
    try:
        while True:
            try:
                client = ViewerClient.connect(f"rerun+http://127.0.0.1:{port}/proxy")
                client.get_state()
                break
            except Exception:  # not listening yet
                assert time.monotonic() < deadline and viewer.poll() is None, "headless viewer did not start"
                time.sleep(0.2)
        client.open(source)
        while True:
            png.write_bytes(client.take_screenshot())
            shares = line_shares(png)
            if min(shares.values()) > MIN_SHARE or time.monotonic() > deadline:
                return shares
            time.sleep(0.5)
    finally:
        os.killpg(viewer.pid, signal.SIGKILL)
        viewer.wait(timeout=30)


#: Share of line-coloured pixels every view must reach (an empty or loading view has 0).
MIN_SHARE = 0.002


@pytest.mark.slow
def test_headless_screenshot_shows_lines_in_every_view(bag_path, tmp_path):
    """The replay of a recording, rendered: lines in each plot and the finger in the 3D view.

    The PNG is kept as test-artifacts/replay_screenshot.png.
    """
    rrd = tmp_path / "replay.rrd"
    assert finger_tap("replay", str(bag_path), "--save", str(rrd)).returncode == 0
    ARTIFACTS.mkdir(exist_ok=True)
    shares = screenshot(str(rrd), ARTIFACTS / "replay_screenshot.png")
    assert min(shares.values()) > MIN_SHARE, shares


@pytest.mark.ros
@pytest.mark.slow
def test_live_stream_from_the_recorder_reaches_a_viewer(tmp_path, ros_domain):
    """``bringup --rerun``'s path: the recorder streams to a gRPC proxy; a viewer connecting later shows it all.

    The PNG is kept as test-artifacts/live_screenshot.png. The MCAP file the recorder writes at the
    same time converts with ``rerun mcap convert`` to one /joint_states/position scalar per message.
    """
    env = private_environment(tmp_path, ros_domain)
    port = free_port()
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    proxy = [RERUN, "--serve-grpc", "--bind", "127.0.0.1", "--port", str(port)]
    mcap = tmp_path / "live.mcap"
    with process(proxy, env), process(recorder(mcap, "rerun:=true", f"rerun_url:={url}"), env) as rec, \
            process(publisher(1.0, "--topics", *ALL_TOPICS), env) as pub:
        counts = published(pub)
        stop(rec, signal.SIGINT)
        ARTIFACTS.mkdir(exist_ok=True)
        shares = screenshot(url, ARTIFACTS / "live_screenshot.png")
    assert min(shares.values()) > MIN_SHARE, shares
    # the file recorded alongside, through Rerun's own MCAP import
    assert check_recording(mcap)["/joint_states"] == counts["joint_states"]
    rrd = tmp_path / "converted.rrd"
    rerun("mcap", "convert", str(mcap), "-o", str(rrd))
    verify(rrd)
    assert rows_per_entity(rrd)["/joint_states/position"] == counts["joint_states"]


def test_study_views_one_recording_per_case(tmp_path):
    """``study --rrd``: every case of a study document re-simulated, one recording each, in one file."""
    import dataclasses

    from test_optim_criteria import record

    from finger_tap.commands.study import write_views
    from finger_tap.optim.records import StudyResults

    excitation = load_coefficients(ROOT / "config" / "example_coefficients.yaml")
    case = record(frequency=excitation.frequency, amplitude=0.31, flexor=tuple(excitation.flexor),
                  extensor=tuple(excitation.extensor))
    results = StudyResults({})
    results.add("sweep", case)
    results.add("mass_50", dataclasses.replace(case, mass_scale=0.5))
    rrd = write_views(default_plant(), default_task(), results, tmp_path / "study.rrd")
    verify(rrd)
    printed = rerun("rrd", "print", str(rrd))
    assert all(name in printed for name in ("sweep 2 Hz, A = 0.31 rad", "mass_50 2 Hz, A = 0.31 rad, mass x0.5"))


def test_wall_clock_stamps_count_from_the_first_joint_state(tmp_path):
    """A simulator paced on the wall clock (no /clock) stamps epoch times: sim_time starts at 0."""
    traj, task = trajectory(rate=1000.0, duration=0.5)
    path = tmp_path / "wall.mcap"
    write_bag(path, Samples(traj, task, epoch=1.8e9))
    run = run_from_topics(read_bag(path).topics)
    np.testing.assert_allclose(run.t, traj.t, atol=1e-6)
    np.testing.assert_allclose(run.t_muscle, traj.t, atol=1e-6)
    np.testing.assert_allclose(run.t_desired, traj.t, atol=1e-6)
