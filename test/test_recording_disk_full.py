"""A full disk during a recorded bring-up (issue 11 item 8), with real processes on a 4 MiB tmpfs.

Policy: the recorder finalizes the recording with everything it received, prints one error line,
leaves the graph and exits with status 1; the bring-up then stops the other nodes cleanly (each
exits 0) and still prints its live-versus-offline summary. Checked: the exit statuses, one error
line and no traceback in any log, the recording read whole by rosbags with its own metadata saying
it stopped early, and the motion still within ``AGREEMENT_LIMIT`` (0.1 deg) of the offline simulation.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from fixtures.rosbags_check import check_recording
from fixtures.small_disk import small_tmpfs
from test_recorder import private_environment

from finger_tap.commands.bringup import AGREEMENT_LIMIT

pytestmark = [pytest.mark.ros, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[1]


def test_disk_full_stops_the_recorder_cleanly_and_keeps_the_recording(tmp_path, ros_domain):
    with small_tmpfs(tmp_path / "disk", "4m") as disk:
        record = disk / "bag"
        run_dir = tmp_path / "run"
        result = subprocess.run(
            [sys.executable, "-m", "finger_tap.cli", "bringup", "--coefficients",
             str(ROOT / "config" / "coefficients_6hz.yaml"), "--duration", "300", "--real-time-factor", "0",
             "--record", str(record), "--run-dir", str(run_dir), "--timeout", "400"],
            env=private_environment(tmp_path, ros_domain), capture_output=True, text=True, timeout=600)
        out = result.stdout + result.stderr
        assert result.returncode == 1, out
        assert "stopped (recorder exited early); exit status: recorder 1, simulator 0, excitation_generator 0, " \
               "optimizer 0" in out, out
        logs = {p.name: p.read_text() for p in run_dir.glob("*.log")}
        assert not [name for name, text in logs.items() if "Traceback" in text], logs
        errors = [line for line in logs["recorder.log"].splitlines() if "error" in line.lower()]
        assert len(errors) == 1 and re.match(r"recorder: error: \[Errno 28\] No space left on device: recording "
                                             r"stopped at \d+ bytes with \d+ messages .* is finalized$", errors[0]), \
            errors
        assert re.search(rf"live vs offline .*\(within {AGREEMENT_LIMIT:g} deg\)", out), out
        counts = check_recording(record)
        meta = yaml.safe_load((record / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        assert meta["custom_data"]["finger_tap.stopped_early"].startswith("No space left on device")
        held = int(re.search(r"with (\d+) messages", errors[0]).group(1))
        assert sum(counts.values()) == held > 1000
