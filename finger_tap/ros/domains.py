"""ROS_DOMAIN_IDs leased host-wide: the tests' and benchmarks' private DDS domains.

Nodes on one domain of one host discover each other whoever started them, so a test that
shares its domain with another process's nodes (a second test suite, a benchmark, a bring-up
by hand) takes their messages for its own: a desired_joint_states stream on another /clock
beside its own joint_states, a publisher it counts that is not the one it started.
A domain id derived from the process id only makes such a collision rare (1 in 100 per pair
of processes, for each test); :func:`lease_domain` rules it out among the processes that lease:
each id is an exclusive lock (``flock``) on a file of :data:`LEASE_DIR`, held until
:meth:`DomainLease.release` or the holder's exit, however it ends (the kernel drops the lock
of a killed process).
"""

from __future__ import annotations

import fcntl
import itertools
import os
import tempfile
from pathlib import Path

#: The ids handed out. 0 is everyone's default; on Linux a participant's ports (7400 + 250 id and up) reach the
#: ephemeral range from id 102 on, so ROS 2 documents 0 to 101 for Linux hosts.
DOMAINS = range(1, 102)
#: Where the lock files live, one per id, shared by every user of the host.
LEASE_DIR = Path(tempfile.gettempdir()) / "finger_tap-ros-domains"

#: Leases taken by this process: each starts its search one id further on, so consecutive tests do not reuse the
#: id just released (its last participants may still be in a peer's discovery cache).
_TAKEN = itertools.count()


class DomainLease:
    """One ROS_DOMAIN_ID that no other leasing process holds until :meth:`release` (or this process ends)."""

    def __init__(self, domain_id: int, fd: int):
        self.domain_id = domain_id
        self._fd: int | None = fd

    def release(self) -> None:
        """Give the id back (closing the lock file drops the lock); a second call does nothing."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> int:
        return self.domain_id

    def __exit__(self, *exc: object) -> None:
        self.release()


def lease_domain(lease_dir: Path = LEASE_DIR) -> DomainLease:
    """A :data:`DOMAINS` id no other process on this host holds a lease on, held until released.

    The search starts at an id that depends on this process and on how many leases it took
    before. Raises RuntimeError if every id is held.
    """
    lease_dir.mkdir(parents=True, exist_ok=True)
    start = os.getpid() * 31 + next(_TAKEN)
    for k in range(len(DOMAINS)):
        domain_id = DOMAINS[(start + k) % len(DOMAINS)]
        try:
            fd = os.open(lease_dir / f"{domain_id}.lock", os.O_RDWR | os.O_CREAT, 0o666)
        except PermissionError:  # another user's file that this one may not open: theirs
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue
        return DomainLease(domain_id, fd)
    raise RuntimeError(f"every ROS_DOMAIN_ID in {DOMAINS.start}..{DOMAINS.stop - 1} is leased by another process "
                       f"on this host (lock files in {lease_dir})")
