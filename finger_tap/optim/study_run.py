"""The whole of ``finger-tap study`` but its outputs: which part runs beside which, all resumable.

1. The Fourier cases (:func:`~finger_tap.optim.study.run_cases`) and, beside them in a worker
   thread (:mod:`finger_tap.optim.beside`), the comparison's free solves, which need none of them.
2. The comparison's Fourier solves (orders and warm starts: from the sweep's records and the
   free optima).
3. The steady-state part (from the sweep's records).

Every record is added and written to study.json by the main thread, in each part's own order, so
the study is the same, record for record, as its parts run one after another. The steady-state
part beside the cases as well (it needs only the sweep's records, solved first) was measured and
not kept: on two cores it made the study no faster (116-125 s against 115 s), the three parts'
threads oversubscribing the cores (210 s CPU against 183 s; docs/OPTIMIZATION.md).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from threadpoolctl import threadpool_limits

from finger_tap.model import Plant
from finger_tap.optim.parametrization_study import ParametrizationPlan, free_solves, run_parametrization
from finger_tap.optim.records import StudyResults
from finger_tap.optim.steady_study import SteadyPlan, run_steady
from finger_tap.optim.study import StudyPlan, open_results, run_cases
from finger_tap.optim.task import Task


def run_study(plant: Plant, task: Task, plan: StudyPlan, path: Path, say: Callable[[str], None], *,
              overwrite: bool = False) -> StudyResults:
    """Solve every part of the study not yet in ``path`` (study.json), writing it after each record; returns
    the results. ``overwrite``: a file of another plan is moved aside (``.bak``) instead of refused."""
    results = open_results(path, plan, overwrite=overwrite, say=say)
    comparison = ParametrizationPlan.make(plan, task)
    # One BLAS thread for the whole run, set before any worker starts: each solve limits BLAS to one thread while
    # it runs (threadpoolctl), and those limits are process-wide, so limits nested in threads that start and end
    # at different times undo each other: with the steady part beside the cases, one thread's exit restored two
    # BLAS threads under another's SLSQP, which changed its rounding and so its optimum (J by up to 0.1 %).
    with threadpool_limits(limits=1, user_api="blas"):
        with free_solves(plant, task, comparison, results, path, say, overwrite=overwrite) as free:
            run_cases(plant, task, plan, results, path, say, after_case=free.collect)
            cases_done = time.perf_counter()
        say(f"free solves: done {time.perf_counter() - cases_done:.0f} s after the Fourier cases")
        run_parametrization(plant, task, comparison, results, path, say, overwrite=overwrite)
        run_steady(plant, task, SteadyPlan.make(plan), results, path, say)
    return results
