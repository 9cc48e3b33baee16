"""Fixtures shared by the test modules that start ROS node processes."""

from __future__ import annotations

import itertools
import signal

import pytest

#: Salts of the domains the ``loop`` fixture takes, one per test (this process's id mixes in).
_SALT = itertools.count(5000)


@pytest.fixture
def loop(request, monkeypatch, tmp_path):
    """(ProcessGroup, Observer) on a ROS domain of their own with localhost discovery; everything is stopped
    afterwards. A module's ``OBSERVER_OPTIONS`` (a dict) are the Observer's keyword arguments."""
    import rclpy

    from finger_tap.ros.observer import Observer
    from finger_tap.ros.processes import ProcessGroup, ros_environment, unique_domain_id

    domain = unique_domain_id(next(_SALT))
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    group = ProcessGroup(tmp_path / "logs", ros_environment(domain))
    rclpy.init()
    observer = Observer(**getattr(request.module, "OBSERVER_OPTIONS", {}))
    try:
        yield group, observer
    finally:
        group.stop(signal.SIGKILL, grace=1.0)
        observer.close()
        rclpy.try_shutdown()
