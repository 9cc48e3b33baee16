"""Starting and stopping ROS node processes: the one place the bring-up and the tests use.

Each process runs in its own session (process group), so a signal reaches exactly it and
its children, and a non-interactive parent's ignored SIGINT is not inherited as ignored.
:class:`ProcessGroup` stops everything it started (SIGINT, then SIGKILL after a grace
time) even when the caller fails, and keeps each process's output in a log file.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


def ros_environment(domain_id: int | None = None, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment for node processes: localhost-only discovery, unbuffered output, optional domain id."""
    env = dict(os.environ if base is None else base)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONUNBUFFERED"] = "1"
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    return env


def _ros_value(value: Any) -> str:
    """A parameter value as ``-p name:=value`` reads it (YAML)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):  # YAML-quoted: '' stays a string (rcl rejects an empty value), so does 'true'
        return "'" + value.replace("'", "''") + "'"
    return repr(value) if isinstance(value, float) else str(value)


@dataclass(frozen=True)
class NodeProcess:
    """One node process: an executable with a parameter file and overrides (``launcher`` runs it)."""

    executable: str  #: node executable, e.g. "simulator" (see finger_tap.nodes.EXECUTABLES)
    parameters: Mapping[str, Any] = field(default_factory=dict)  #: ``-p name:=value`` overrides
    params_file: str | None = None  #: ``--params-file``
    launcher: tuple[str, ...] = ("-m", "finger_tap.nodes")  #: Python arguments before the executable

    def command(self) -> list[str]:
        """The argv: the same Python, ``-m finger_tap.nodes NAME --ros-args --params-file F -p k:=v ...``."""
        argv = [sys.executable, *self.launcher, self.executable, "--ros-args"]
        if self.params_file:
            argv += ["--params-file", str(self.params_file)]
        for name, value in self.parameters.items():
            argv += ["-p", f"{name}:={_ros_value(value)}"]
        return argv


class ProcessGroup:
    """Processes started in their own sessions, each logging to ``log_dir/<name>.log``; stops all on exit."""

    def __init__(self, log_dir: str | Path, env: Mapping[str, str] | None = None):
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = dict(env) if env is not None else ros_environment()
        self.processes: dict[str, subprocess.Popen] = {}

    def start(self, name: str, argv: Sequence[str]) -> subprocess.Popen:
        """Start ``argv`` as ``name`` (unique), output to its log file."""
        if name in self.processes:
            raise ValueError(f"process '{name}' already started")
        with open(self.log_path(name), "wb") as log:
            proc = subprocess.Popen(list(argv), stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                    env=self.env, start_new_session=True)
        self.processes[name] = proc
        return proc

    def start_node(self, node: NodeProcess, name: str | None = None) -> subprocess.Popen:
        """Start one :class:`NodeProcess` (named after its executable unless ``name``)."""
        return self.start(name or node.executable, node.command())

    def log_path(self, name: str) -> Path:
        """Where the output of process ``name`` goes."""
        return self.log_dir / f"{name}.log"

    def log(self, name: str) -> str:
        """Output of process ``name`` so far."""
        return self.log_path(name).read_text(errors="replace")

    def exited(self) -> dict[str, int]:
        """Processes that have ended, with their exit status."""
        return {n: p.returncode for n, p in self.processes.items() if p.poll() is not None}

    def send(self, sig: int, names: Sequence[str] | None = None) -> None:
        """Send ``sig`` to the process groups of ``names`` (default: all still running)."""
        for name in names or list(self.processes):
            proc = self.processes[name]
            if proc.poll() is None:
                try:
                    os.killpg(proc.pid, sig)
                except ProcessLookupError:
                    pass

    def stop(self, sig: int = signal.SIGINT, grace: float = 15.0) -> dict[str, int]:
        """Send ``sig`` to every running process, wait up to ``grace`` s, then SIGKILL; exit statuses."""
        self.send(sig)
        deadline = time.monotonic() + grace
        for proc in self.processes.values():
            try:
                proc.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        return {n: p.returncode for n, p in self.processes.items()}

    def __enter__(self) -> ProcessGroup:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

