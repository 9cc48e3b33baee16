"""The environment of the workers a LocalCluster starts, and the forkserver they are forked from.

Light on purpose (the standard library and dask's config): a command imports it first and starts the
forkserver, so that the workers' imports run beside the command's own (:func:`start_worker_imports`).

Forked, not spawned: a spawned worker imports what a solve needs itself, 2.6 s of CPU each on this
2-core machine (scipy.stats, through cma, 1.1 s of it), so a study's first solve began 6.2 s in; forked
from a forkserver that imported them once, while the command imported its own, 4.1 s in
(``finger-tap study``, 25 December). The forkserver is a single-threaded process that has run no
compiled kernel, so its forks are safe; it ends when this process does (it reads a pipe from it).
"""

from __future__ import annotations

import os

#: What a worker imports to run a study's solve, draw its figures or evaluate a subject: the forkserver imports
#: them once.
WORKER_MODULES = ("distributed", "numpy", "scipy", "finger_tap.population.worker", "finger_tap.population.subject",
                  "finger_tap.optim.study", "finger_tap.optim.parametrization_study", "finger_tap.optim.steady_study",
                  "finger_tap.optim.study_outputs")

#: Variables of Dask's default worker environment left out: ``MALLOC_TRIM_THRESHOLD_=65536`` (to hand freed memory
#: back to the system) fixes glibc's trim and mmap thresholds, so the solver's large numpy temporaries are mapped,
#: faulted in and unmapped again each time: +7.5 and +13 % CPU over 8 quick subjects in one process (24 December).
LEFT_OUT_ENVIRON = ("MALLOC_TRIM_THRESHOLD_",)


def worker_config() -> dict[str, object]:
    """Dask settings of the workers this process starts (a LocalCluster's; a remote cluster's workers are started
    with ``NUMBA_NUM_THREADS=1`` by whoever starts them: docs/POPULATION.md): Dask's worker environment with one
    numba thread and without :data:`LEFT_OUT_ENVIRON`, forked from the forkserver, no statistical profiler, and a
    waiting task handed to the first worker free, in priority order (a worker-saturation of 1: at Dask's 1.1 each
    single-threaded worker also held the next task in its own queue, so a study's steady-state solve, the highest
    priority, waited behind it: 25 s of such waits in one study). A nanny also sets the environment in this process
    before it starts its worker (:func:`~finger_tap.population.runner.dask_client` undoes that once the workers
    are up)."""
    import dask

    environ = {k: v for k, v in dask.config.get("distributed.nanny.pre-spawn-environ", {}).items()
               if k not in LEFT_OUT_ENVIRON}
    return {"distributed.nanny.pre-spawn-environ": {**environ, "NUMBA_NUM_THREADS": 1},
            "distributed.worker.multiprocessing-method": "forkserver",
            "distributed.worker.profile.enabled": False, "distributed.scheduler.worker-saturation": 1.0}


def start_worker_imports() -> None:
    """Start the forkserver (nothing if it runs), importing :data:`WORKER_MODULES` with the workers' environment
    (:func:`worker_config`: one numba thread, one BLAS thread). A command calls it first, so that those imports
    run beside its own; :func:`~finger_tap.population.runner.dask_client` calls it in any case."""
    import multiprocessing
    import multiprocessing.forkserver

    multiprocessing.get_context("forkserver").set_forkserver_preload(list(WORKER_MODULES))
    spawn_environ = {k: str(v) for k, v in worker_config()["distributed.nanny.pre-spawn-environ"].items()}
    saved = {k: os.environ.get(k) for k in spawn_environ}
    os.environ.update(spawn_environ)
    try:
        multiprocessing.forkserver.ensure_running()
    finally:
        restore_environ(saved)


def restore_environ(environ: dict[str, str | None]) -> None:
    """Put these variables of this process's environment back to ``environ``'s values (None: unset)."""
    for key, value in environ.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value
