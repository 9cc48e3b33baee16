"""Host-wide ROS_DOMAIN_ID leases (finger_tap.ros.domains): real lock files, real processes holding them."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest

from finger_tap.ros.domains import DOMAINS, lease_domain

#: A process that leases one id in the folder argv[1], prints it and holds it until killed.
HOLDER = """
import sys, time
from pathlib import Path
from finger_tap.ros.domains import lease_domain
lease = lease_domain(Path(sys.argv[1]))
print(lease.domain_id, flush=True)
time.sleep(600)
"""


def holder(lease_dir: Path) -> tuple[subprocess.Popen, int]:
    """A process holding a lease in ``lease_dir``, and its id."""
    proc = subprocess.Popen([sys.executable, "-c", HOLDER, str(lease_dir)], stdout=subprocess.PIPE, text=True)
    return proc, int(proc.stdout.readline())


def test_leases_held_at_once_in_one_process_are_distinct_and_in_the_linux_range(tmp_path):
    leases = [lease_domain(tmp_path) for _ in range(len(DOMAINS))]
    try:
        ids = [lease.domain_id for lease in leases]
        assert sorted(ids) == list(DOMAINS) and min(ids) == 1 and max(ids) == 101
        with pytest.raises(RuntimeError, match=r"every ROS_DOMAIN_ID in 1\.\.101 is leased"):
            lease_domain(tmp_path)
        leases[0].release()
        leases[0].release()  # twice: nothing more
        again = lease_domain(tmp_path)
        assert again.domain_id == ids[0]  # the one id given back
        again.release()
    finally:
        for lease in leases:
            lease.release()


def test_an_id_another_process_holds_is_never_handed_out_until_that_process_is_killed(tmp_path):
    proc, held = holder(tmp_path)
    try:
        taken = [lease_domain(tmp_path) for _ in range(len(DOMAINS) - 1)]
        assert held not in {lease.domain_id for lease in taken}
        with pytest.raises(RuntimeError):
            lease_domain(tmp_path)
        proc.send_signal(signal.SIGKILL)  # the kernel drops a killed holder's lock
        proc.wait(30)
        freed = lease_domain(tmp_path)
        assert freed.domain_id == held
        for lease in [*taken, freed]:
            lease.release()
    finally:
        proc.kill()
        proc.wait()
        proc.stdout.close()
