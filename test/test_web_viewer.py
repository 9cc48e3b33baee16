"""``finger-tap replay --serve-web`` in a real browser (issue 10 item 9): the address it prints opens the recording, on
127.0.0.1, in headless Chromium (Debian's package) with no network at all.

The check runs in a network namespace of its own whose only interface is the loopback (``unshare --net``, root;
CI has it), with every outside host unresolvable in Chromium as well. The screenshot must show plotted lines in every
view of the blueprint and the finger in the 3D view; it stays in test-artifacts/web_viewer.png.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from fixtures.chromium import chromium
from fixtures.synthetic import ALL_TOPICS, Samples, trajectory, write_bag
from fixtures.web_viewer_check import MIN_SHARE

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[1]
ARTIFACTS = ROOT / "test-artifacts"
CHECK = ROOT / "test" / "fixtures" / "web_viewer_check.py"


def no_network_prefix() -> list[str]:
    """The command prefix that runs a program in a new network namespace with only 'lo' (up)."""
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        pytest.fail("unshare and ip (util-linux, iproute2) are needed to run the browser with no network")
    probe = subprocess.run(["unshare", "--net", "true"], capture_output=True, text=True)
    if probe.returncode != 0:
        pytest.fail(f"cannot make a network namespace here (unshare --net: {probe.stderr.strip()}); run as root")
    return ["unshare", "--net", "sh", "-c", 'ip link set lo up && exec "$0" "$@"']


def test_the_printed_address_shows_the_recording_in_headless_chromium(tmp_path):
    assert chromium() is not None, "chromium is not installed: make viewer-deps installs Debian's package"
    traj, task = trajectory(1000.0, 2.0)
    bag = tmp_path / "run_bag"
    write_bag(bag, Samples(traj, task, topics=ALL_TOPICS), chunk_size=64 * 1024)  # every view has lines
    ARTIFACTS.mkdir(exist_ok=True)
    png = ARTIFACTS / "web_viewer.png"
    env = dict(os.environ, XDG_CONFIG_HOME=str(tmp_path / "xdg"), XDG_DATA_HOME=str(tmp_path / "xdg"),
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    result = subprocess.run([*no_network_prefix(), sys.executable, str(CHECK), str(bag), str(png)], env=env,
                            capture_output=True, text=True, timeout=400)
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert result.returncode == 0, (report, result.stderr[-3000:])
    port, grpc = report["port"], report["grpc_port"]
    assert report["url"] == f"http://127.0.0.1:{port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
    assert report["title"] == "Rerun Viewer"
    assert min(report["shares"].values()) > MIN_SHARE, report["shares"]
    assert report["server_exit"] == 0  # SIGTERM: a clean stop
