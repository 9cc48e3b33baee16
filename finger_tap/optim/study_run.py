"""The whole of ``finger-tap study`` but its outputs: every solve a task on a Dask cluster, handed out as soon as
what it continues from is done.

The study has three parts, each a :class:`~finger_tap.optim.schedule.Part`: the Fourier cases
(:class:`~finger_tap.optim.study.FourierCases`), the comparison with free excitations
(:class:`~finger_tap.optim.parametrization_study.Comparison`) and the steady-state part
(:class:`~finger_tap.optim.steady_study.SteadyCycles`). A part says which of its solves are
ready: those whose inputs (the records they continue from) are in the results.
:func:`~finger_tap.optim.schedule.run_parts`
submits each ready solve to the cluster at once, by default a LocalCluster of one single-threaded
worker process per core (:func:`~finger_tap.population.runner.dask_client`, the population
study's), and takes each result in this process as it arrives: added to the results and written
to study.json at once, so Ctrl-C keeps every finished solve and a rerun resumes.

Why processes: run one after another in one process, each solve on two threads, the study kept
1.2 to 1.8 of the two cores busy (SLSQP and the Python around the compiled passes hold the GIL);
the steady-state part took 28 s on two threads and 29 s on one (docs/OPTIMIZATION.md).

Why the records do not depend on the schedule: a solve's inputs are those it had one after
another (the records of the solves before it in its part's order that it continues from), and
a solve on one thread takes the same path as on two, bit for bit (:func:`~finger_tap.optim.solve.run_starts`).
So the results are the same however many workers there are and whatever order solves finish in
(``test_study_resume.py``, ``test_parametrization.py``), as long as each worker runs one solve at a
time: two in one process would share numpy's global random state, which CMA-ES seeds and draws from.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from finger_tap.model import Plant
from finger_tap.optim.parametrization_study import Comparison, ParametrizationPlan
from finger_tap.optim.records import StudyResults
from finger_tap.optim.schedule import Part
from finger_tap.optim.steady_study import SteadyCycles, SteadyPlan
from finger_tap.optim.study import FourierCases, StudyPlan, open_results
from finger_tap.optim.task import Task


def study_parts(plant: Plant, task: Task, plan: StudyPlan, path: Path, say: Callable[[str], None], *,
                overwrite: bool = False) -> tuple[StudyResults, list[Part]]:
    """The results to continue from ``path`` (study.json) and the study's three parts, for
    :func:`~finger_tap.optim.schedule.run_parts`. A file or stored part of another plan, or one that cannot be
    read, raises :class:`~finger_tap.optim.records.StudyFileError` here, before any worker starts (``overwrite``:
    it is moved aside, ``.bak``, instead)."""
    results = open_results(path, plan, overwrite=overwrite, say=say)
    parts = [
        FourierCases(plant, task, plan, results),
        Comparison(plant, task, ParametrizationPlan.make(plan, task), results, path, say, overwrite=overwrite),
        SteadyCycles(plant, task, SteadyPlan.make(plan), results, say),
    ]
    return results, parts
