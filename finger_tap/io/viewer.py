"""Rerun viewer processes that end with the process that started them.

``rerun`` in a venv's ``bin/`` is a Python wrapper that runs the real viewer binary as its own
child; ending the wrapper leaves the binary (and its servers) running. So :func:`rerun_binary`
finds the binary itself (``rerun_cli/rerun``, as the wrapper does), and :class:`ViewerProcess`
starts it in the command's process group (a terminal's Ctrl-C reaches both), set to receive
SIGTERM if the command dies (``PR_SET_PDEATHSIG``, Linux: a SIGKILLed command leaves nothing
behind), and ends it on leaving the ``with`` block: SIGTERM, SIGKILL after a grace time, with
SIGINT and SIGTERM held off meanwhile so a second Ctrl-C cannot cut that short.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import importlib.util
import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from types import FrameType

from finger_tap.errors import InputError

_PR_SET_PDEATHSIG = 1
#: Seconds a viewer gets to end after SIGTERM before SIGKILL.
GRACE = 5.0


def rerun_binary() -> str:
    """The Rerun viewer binary of the installed rerun-sdk (else a ``rerun`` on PATH)."""
    spec = importlib.util.find_spec("rerun_cli")  # rerun-sdk's package of the binary (its wrapper's own lookup)
    if spec is not None and spec.origin:
        binary = Path(spec.origin).with_name("rerun")
        if binary.is_file() and os.access(binary, os.X_OK):
            return str(binary)
    local = Path(sys.executable).with_name("rerun")
    found = str(local) if local.exists() else shutil.which("rerun")
    if found is None:
        raise InputError("the 'rerun' executable (rerun-sdk) is not installed")
    return found


def _end_with_parent() -> None:
    """In the child before exec: SIGTERM when the parent dies (Linux only; a no-op elsewhere)."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):
        pass


class Stopped(Exception):  # noqa: N818 - a request to stop, not an error
    """SIGINT or SIGTERM arrived."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


@contextlib.contextmanager
def stop_on_signals() -> Iterator[None]:
    """SIGINT and SIGTERM raise :class:`Stopped` in the main thread while inside the block."""

    def handle(signum: int, _frame: FrameType | None) -> None:
        raise Stopped(signum)

    previous = {s: signal.signal(s, handle) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


class ViewerProcess:
    """A Rerun viewer child that never outlives the command (see the module docstring)."""

    def __init__(self, args: Sequence[str], stdin: bytes | None = None, quiet: bool = False) -> None:
        self.argv = [rerun_binary(), *args]
        self._stdin = stdin
        self._quiet = quiet
        self.process: subprocess.Popen | None = None

    def __enter__(self) -> ViewerProcess:
        out = subprocess.DEVNULL if self._quiet else None
        self.process = subprocess.Popen(self.argv, stdin=subprocess.PIPE if self._stdin is not None else None,
                                        stdout=out, stderr=out, preexec_fn=_end_with_parent)
        if self._stdin is not None:
            assert self.process.stdin is not None
            try:
                self.process.stdin.write(self._stdin)
                self.process.stdin.close()
            except BrokenPipeError:
                pass  # the viewer ended at once; wait() says how
        return self

    @property
    def pid(self) -> int:
        assert self.process is not None
        return self.process.pid

    def wait(self) -> int:
        """Wait for the viewer to end by itself; its exit status."""
        assert self.process is not None
        return self.process.wait()

    def stop(self) -> None:
        """SIGTERM to the viewer, SIGKILL after :data:`GRACE` s; waits for it (SIGINT/SIGTERM held off meanwhile)."""
        proc = self.process
        if proc is None or proc.poll() is not None:
            return
        held = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        try:
            for sig in (signal.SIGTERM, signal.SIGKILL):
                with contextlib.suppress(ProcessLookupError):
                    proc.send_signal(sig)
                try:
                    proc.wait(GRACE)
                    return
                except subprocess.TimeoutExpired:
                    continue
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, held)

    def __exit__(self, *exc: object) -> None:
        self.stop()
