"""Running the subjects on Dask distributed: one task per subject, each result on disk as it arrives.

By default a LocalCluster on this machine, one single-threaded worker process per core (forked from
the forkserver of :mod:`~finger_tap.population.forkserver`), its scheduler on 127.0.0.1 and no
dashboard; with ``scheduler`` the same code runs against an existing
cluster (``tcp://host:8786``, e.g. dask-jobqueue's SLURMCluster, README). Every worker is made ready
by :class:`~finger_tap.population.worker.WarmUp` before its first task. Results stream back in
completion order and each is written at once (:func:`~finger_tap.population.table.write_part`).
A worker process that dies mid-task is restarted by its nanny and the scheduler reruns the task
elsewhere; a result that arrives for a subject already on disk is dropped, so none is missing or
duplicated.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from finger_tap.errors import InputError
from finger_tap.population.forkserver import restore_environ, start_worker_imports, worker_config
from finger_tap.population.subject import Problem, Subject, SubjectRecord, evaluate
from finger_tap.population.table import write_part
from finger_tap.population.worker import WarmUp


def default_workers() -> int:
    """One worker per core this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


@contextlib.contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None) -> Iterator:
    """A connected ``distributed.Client``: to ``scheduler``, or to a new LocalCluster of ``workers`` processes.

    Either way every worker runs :class:`WarmUp` (also those that join later or are restarted). This process's
    environment is left as it was: a LocalCluster's nannies write their workers' variables into it before each spawn
    (``NUMBA_NUM_THREADS=1`` among them: numba here, its threads launched with another count, then refuses to run a
    parallel kernel), so they are put back once the workers are up and again at the end.
    """
    import dask
    from distributed import Client, LocalCluster

    # for the workers of a LocalCluster, including those restarted after a crash (so for as long as the client
    # lives): one numba thread each, set before the process starts (numba reads it at import; with its default
    # of one per core, two workers on two cores ran four threads: 1.58x the throughput of one worker); and no
    # statistical profiler sampling the task's thread every 10 ms; and glibc's malloc left to its own thresholds
    with dask.config.set(worker_config()):
        environ = {k: os.environ.get(k) for k in dask.config.get("distributed.nanny.pre-spawn-environ")}
        if scheduler is not None:
            try:
                client = Client(scheduler, timeout="20s")
            except (OSError, TimeoutError) as exc:
                raise InputError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
            try:
                single_threaded(client, scheduler)
            except InputError:
                client.close()
                raise
            cluster = None
        else:
            # no dashboard; the scheduler's own HTTP endpoints (health, metrics) on a free port of 127.0.0.1
            start_worker_imports()
            cluster = LocalCluster(n_workers=workers or default_workers(), threads_per_worker=1, processes=True,
                                   host="127.0.0.1", dashboard_address=None, silence_logs=logging.ERROR,
                                   scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
            client = Client(cluster)
        try:
            restore_environ(environ)
            client.register_plugin(WarmUp())
            yield client
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
            restore_environ(environ)


def single_threaded(client, scheduler: str) -> None:
    """Refuse a cluster whose workers run more than one thread each (an :class:`InputError` naming ``--scheduler``):
    two solves in one process would share numpy's global random state, which CMA-ES seeds and draws from, and
    BLAS's process-wide thread limit, so their results would depend on the schedule. Workers that join later
    are not seen here."""
    threads = {address: info["nthreads"] for address, info in client.scheduler_info()["workers"].items()}
    several = {address: n for address, n in threads.items() if n != 1}
    if several:
        address, n = next(iter(several.items()))
        raise InputError(f"--scheduler {scheduler}: {len(several)} of its {len(threads)} workers run more than one "
                         f"thread ({address}: {n}); the solves need single-threaded workers "
                         "(dask worker --nthreads 1), or their results would depend on the schedule")


def run_subjects(client, problem: Problem, subjects: Sequence[Subject], out: Path, tag: str,
                 on_record: Callable[[SubjectRecord], None]) -> None:
    """Evaluate ``subjects`` on the cluster, writing each finished one to ``out`` and passing it to ``on_record``.

    ``tag`` makes the task keys unique to this run's design. On KeyboardInterrupt the tasks left are
    cancelled and the interrupt goes on; what is written stays.
    """
    from distributed import as_completed

    names = list(problem.space.names)
    # the problem (a few kB) travels in every task rather than scattered once: a scattered copy would be lost
    # with the last worker holding it, and with it every task left
    futures = client.map(evaluate, subjects, problem=problem, key=[f"finger-tap-{tag}-{s.index}" for s in subjects])
    try:
        for future in as_completed(futures):
            record = future.result()
            future.release()
            if write_part(out, record, names):
                on_record(record)
    except BaseException:
        client.cancel(futures)
        raise
