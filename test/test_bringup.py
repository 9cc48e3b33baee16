"""``finger-tap bringup`` end to end: live vs offline within ``AGREEMENT_LIMIT`` (0.1 deg RMS), clean stops on
SIGINT/SIGTERM."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from finger_tap.commands.bringup import AGREEMENT_LIMIT
from finger_tap.ros.processes import ros_environment

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
COEFFICIENTS = str(ROOT / "config" / "coefficients_6hz.yaml")
ALL_ZERO = "exit status: simulator 0, excitation_generator 0, optimizer 0"


def bringup(tmp_path: Path, *args: str, coefficients: str | None = COEFFICIENTS) -> subprocess.Popen:
    env = ros_environment()  # the test's leased domain (``processes``)
    source = ["--coefficients", coefficients] if coefficients else []
    return subprocess.Popen([sys.executable, "-m", "finger_tap.cli", "bringup", *source,
                             "--run-dir", str(tmp_path / "run"), *args], cwd=tmp_path, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)


@pytest.fixture
def processes(ros_domain):
    """The bring-ups a test starts, on its leased domain; one still running at the end gets SIGTERM (it stops its
    nodes, which run in sessions of their own: a SIGKILL would leave them running), SIGKILL after 60 s."""
    started: list[subprocess.Popen] = []
    yield started
    for proc in started:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(60)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def difference_rms(output: str) -> float:
    """The summary's live vs offline RMS, deg."""
    match = re.search(r"live vs offline\s+([0-9.]+) deg RMS, [0-9.]+ deg max \((within|EXCEEDS) ([0-9.]+) deg\)",
                      output)
    assert match, output
    assert float(match.group(3)) == AGREEMENT_LIMIT and (match.group(2) == "within") == (
        float(match.group(1)) <= AGREEMENT_LIMIT), output
    return float(match.group(1))


@pytest.mark.parametrize("rtf, publish_rate", [("1", "1000"), ("0", "100")], ids=["real-time", "lockstep-100Hz"])
def test_live_motion_matches_the_offline_simulation(tmp_path, processes, rtf, publish_rate):
    """Lockstep with joint_states (and desired_joint_states) at 100 Hz: the bench's fast configuration."""
    proc = bringup(tmp_path, "--duration", "2", "--real-time-factor", rtf, "--publish-rate", publish_rate)
    processes.append(proc)
    output, _ = proc.communicate(timeout=300)
    assert proc.returncode == 0, output
    assert "stopped (end of --duration)" in output and ALL_ZERO in output, output
    assert difference_rms(output) <= AGREEMENT_LIMIT, output


def test_publish_rate_must_divide_the_command_rate(tmp_path):
    out = subprocess.run([sys.executable, "-m", "finger_tap.cli", "bringup", "--publish-rate", "300"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "--publish-rate must divide --rate (1000 Hz)" in out.stderr, out.stderr


def test_optimizer_solving_at_start_drives_the_motion(tmp_path, processes):
    proc = bringup(tmp_path, "--frequency", "5", "--quick", "--duration", "1.5", coefficients=None)
    processes.append(proc)
    output, _ = proc.communicate(timeout=600)
    assert proc.returncode == 0 and ALL_ZERO in output, output
    assert difference_rms(output) <= AGREEMENT_LIMIT, output
    assert (tmp_path / "run" / "coefficients.yaml").is_file()


@pytest.mark.parametrize("sig, reason", [(signal.SIGINT, "Ctrl-C"), (signal.SIGTERM, "SIGTERM")],
                         ids=["SIGINT", "SIGTERM"])
def test_signal_stops_bringup_and_every_node_cleanly(tmp_path, processes, sig, reason):
    proc = bringup(tmp_path, "--duration", "1000")
    processes.append(proc)
    log = tmp_path / "run" / "simulator.log"
    deadline = time.monotonic() + 180
    while not (log.is_file() and "motion starts" in log.read_text()):  # polls a file, no fixed sleep
        assert proc.poll() is None and time.monotonic() < deadline, proc.stdout.read()
        time.sleep(0.1)
    proc.send_signal(sig)
    output, _ = proc.communicate(timeout=120)
    assert proc.returncode == 0, output
    assert f"stopped ({reason})" in output and ALL_ZERO in output, output
    assert difference_rms(output) <= AGREEMENT_LIMIT, output
