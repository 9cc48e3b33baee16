"""Orphans (issue 11 item 10): the Rerun server behind ``replay --serve-web`` ends with the command, whether it is
stopped by SIGTERM or SIGINT to its PID alone, or killed (SIGKILL). Facts: the process table and the sockets that
listen (``ss``)."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from fixtures.synthetic import Samples, trajectory, write_bag

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    traj, task = trajectory(1000.0, 0.5)
    path = tmp_path_factory.mktemp("bag") / "run.mcap"
    write_bag(path, Samples(traj, task))
    return path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def children(pid: int) -> list[int]:
    found = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        found += [int(c) for c in (task / "children").read_text().split()]
    return found


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


def listening(ports: set[int]) -> set[int]:
    out = subprocess.run(["ss", "-ltnH"], capture_output=True, text=True, check=True).stdout
    return {int(m.group(1)) for m in re.finditer(r":(\d+)\s", out)} & ports


def serve(bag: Path, tmp_path: Path) -> tuple[subprocess.Popen, int, set[int]]:
    """replay --serve-web in its own session (signals below go to its PID only); (process, viewer pid, ports)."""
    ports = {free_port(), free_port()}
    web, grpc = sorted(ports)
    env = dict(os.environ, XDG_CONFIG_HOME=str(tmp_path / "xdg"), XDG_DATA_HOME=str(tmp_path / "xdg"))
    proc = subprocess.Popen([sys.executable, "-m", "finger_tap.cli", "replay", str(bag), "--serve-web", "--port",
                             str(web), "--grpc-port", str(grpc)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    assert proc.stdout is not None
    for line in proc.stdout:
        if line.startswith("serving "):
            break
    deadline = time.monotonic() + 120
    while listening(ports) != ports:
        assert time.monotonic() < deadline and proc.poll() is None, "the server never listened"
        time.sleep(0.2)
    [viewer] = children(proc.pid)
    return proc, viewer, ports


def gone(viewer: int, ports: set[int]) -> bool:
    deadline = time.monotonic() + 30
    while alive(viewer) or listening(ports):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.1)
    return True


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_to_the_replay_pid_ends_its_server(bag, tmp_path, sig):
    proc, viewer, ports = serve(bag, tmp_path)
    try:
        os.kill(proc.pid, sig)
        assert proc.wait(timeout=30) == 0
        assert gone(viewer, ports), "the Rerun server outlived replay"
    finally:
        for pid in (proc.pid, viewer):
            if alive(pid):
                os.kill(pid, signal.SIGKILL)
        proc.communicate(timeout=30)


def test_a_killed_replay_takes_its_server_along(bag, tmp_path):
    proc, viewer, ports = serve(bag, tmp_path)
    try:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        assert gone(viewer, ports), "the Rerun server outlived a SIGKILLed replay"
    finally:
        if alive(viewer):
            os.kill(viewer, signal.SIGKILL)
        proc.communicate(timeout=30)
