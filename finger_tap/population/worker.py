"""Each Dask worker made ready once: one numba thread, every compiled kernel loaded before its first task.

:class:`WarmUp` is a worker plugin: the scheduler runs its ``setup`` on every worker that joins,
including one the nanny restarts after a crash, before the worker takes tasks. It sets
``NUMBA_NUM_THREADS=1`` where numba is not loaded yet (a worker is one core; numba reads it at
import, so this module imports nothing of numba or finger_tap's numerics at top level; a
LocalCluster's workers get it before they start, :func:`~finger_tap.population.forkserver.worker_config`,
as distributed imports numba first), then solves a tiny problem in a thread
(the worker's event loop keeps answering the scheduler) so that every kernel a subject uses is
loaded from numba's on-disk cache, or compiled into it, once per worker process: a task then
finds them loaded (:func:`loaded_kernels` stays the same across tasks; tested).
"""

from __future__ import annotations

import asyncio
import os
import sys
import time
from pathlib import Path

from distributed.diagnostics.plugin import WorkerPlugin

from finger_tap.shutdown import freeze_for_exit

#: What the warm-up found in this process (read back with ``client.run(state)``).
_STATE: dict[str, float | int] = {}


def warm_up() -> None:
    """Load (or compile) every kernel a subject's evaluation runs, by a tiny solve and its record."""
    from finger_tap.model import default_plant
    from finger_tap.optim import SolveSettings, default_task, optimize
    from finger_tap.optim.case_metrics import case_record
    from finger_tap.optim.study import continuation

    plant, task = default_plant(), default_task().replace(frequency=6.0)
    tiny = SolveSettings(starts=1, global_evaluations=12, sqp_iterations=2, sqp_rounds=1)
    first = optimize(plant, task, settings=tiny)
    record = case_record(plant, task, first, mass_scale=1.0, specific_tension=50.0)
    optimize(plant, task, settings=tiny, initial=continuation(plant, task, [record]))


def loaded_kernels() -> int:
    """Compiled overloads held by finger_tap's numba dispatchers in this process."""
    from numba.core.dispatcher import Dispatcher

    seen: set[int] = set()
    total = 0
    for name, module in list(sys.modules.items()):
        if not name.startswith("finger_tap") or module is None:
            continue
        for value in vars(module).values():
            if isinstance(value, Dispatcher) and id(value) not in seen:
                seen.add(id(value))
                total += len(value.overloads)
    return total


def state() -> dict[str, float | int]:
    """This worker's warm-up: seconds, kernels loaded after it and now, numba's thread count, process, package, and
    ``MALLOC_TRIM_THRESHOLD_`` ('' when unset)."""
    import numba

    import finger_tap

    return {**_STATE, "kernels_now": loaded_kernels(), "numba_threads": numba.get_num_threads(),
            "pid": os.getpid(), "package": str(Path(finger_tap.__file__).resolve()),
            "malloc_trim_threshold": os.environ.get("MALLOC_TRIM_THRESHOLD_", "")}


class WarmUp(WorkerPlugin):
    """Per worker process: one numba thread, every kernel loaded before the first task; a quick exit."""

    name = "finger-tap-warm-up"

    async def setup(self, worker) -> None:
        if "numba" not in sys.modules:
            os.environ["NUMBA_NUM_THREADS"] = "1"
        tic = time.perf_counter()
        await asyncio.to_thread(warm_up)
        _STATE.update(warm_up_seconds=time.perf_counter() - tic, kernels_after_warm_up=loaded_kernels())

    def teardown(self, worker) -> None:
        """The worker is closing: its process exits next, and the LocalCluster's close waits for it (0.9 s for
        two workers, 0.1 s frozen: :func:`freeze_for_exit`)."""
        freeze_for_exit()
