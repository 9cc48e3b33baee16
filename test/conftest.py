"""Fixtures shared by test modules: ROS node processes on a domain of their own; an in-process Dask cluster."""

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


@pytest.fixture
def study_client():
    """A ``distributed.Client`` of one in-process worker with two threads (real Dask scheduling, no process start-up:
    the study's command runs its solves on worker processes, ``test_study_quick.py``).

    One BLAS thread throughout, as a worker process has: each solve limits BLAS to one thread while it runs
    (threadpoolctl), and those limits are process-wide, so two solves' limits in two threads that start and end at
    different times undo each other, which changes SLSQP's rounding and so its optimum."""
    from distributed import Client
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"), \
            Client(processes=False, n_workers=1, threads_per_worker=2, dashboard_address=None) as client:
        yield client
