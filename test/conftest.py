"""Fixtures shared by test modules: ROS node processes on a domain of their own; the study's Dask cluster."""

from __future__ import annotations

import signal
from collections.abc import Iterator

import pytest


@pytest.fixture
def ros_domain(monkeypatch) -> Iterator[int]:
    """A ROS_DOMAIN_ID leased for the test (no other process on this host that leases holds it:
    :func:`~finger_tap.ros.domains.lease_domain`), set with localhost discovery in this process's environment,
    which :func:`~finger_tap.ros.processes.ros_environment` passes on to the processes the test starts."""
    from finger_tap.ros.domains import lease_domain

    with lease_domain() as domain:
        monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
        monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        yield domain


@pytest.fixture
def loop(request, ros_domain, tmp_path):
    """(ProcessGroup, Observer) on a leased ROS domain (``ros_domain``) with localhost discovery; everything is
    stopped afterwards. A module's ``OBSERVER_OPTIONS`` (a dict) are the Observer's keyword arguments."""
    import rclpy

    from finger_tap.ros.observer import Observer
    from finger_tap.ros.processes import ProcessGroup, ros_environment

    group = ProcessGroup(tmp_path / "logs", ros_environment())
    rclpy.init()
    observer = Observer(**getattr(request.module, "OBSERVER_OPTIONS", {}))
    try:
        yield group, observer
    finally:
        group.stop(signal.SIGKILL, grace=1.0)
        observer.close()
        rclpy.try_shutdown()


@pytest.fixture(scope="module")
def study_client():
    """The study's cluster as ``finger-tap study`` starts it (:func:`~finger_tap.population.runner.dask_client`): a
    LocalCluster of two single-threaded worker processes, shared by a module's tests and closed after them (idle
    workers left to later modules would take their share of the cores from timing tests).

    Processes, not an in-process cluster's threads: two solves in one process share numpy's global random state,
    which CMA-ES (``cma``) seeds and draws from, and threadpoolctl's process-wide BLAS limits."""
    from finger_tap.population.runner import dask_client

    with dask_client(2) as client:
        yield client
