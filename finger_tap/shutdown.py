"""Leaving a process quickly: its objects left to the kernel instead of deallocated one by one.

At exit the interpreter tears down every module and the objects they hold; for the scientific
stack a command imports (numba, scipy.stats, cma, matplotlib, distributed) that took 0.7 s on
this 2-core machine, 0.1 s with the objects frozen first (``gc.freeze``: the final collection
then leaves them alone). A LocalCluster's close waits for that in each worker: 0.9 s for two,
0.1 s frozen.
"""

from __future__ import annotations

import gc


def freeze_for_exit() -> None:
    """Freeze every object tracked by the garbage collector, for a process about to end: objects in reference
    cycles are never collected after this (so their finalizers do not run), which is why only the last step of a
    process calls it, once every file it wrote is closed."""
    gc.freeze()
