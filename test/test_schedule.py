"""The study's schedule: which waiting solve a free worker takes (finger_tap.optim.schedule, population.forkserver)."""

from __future__ import annotations

import os

import pytest

from finger_tap.optim import default_task
from finger_tap.optim.schedule import OTHERS, STEADY_CHAIN, SWEEP, chain_lengths
from finger_tap.optim.study import StudyPlan, continued_from


def test_chain_lengths_count_the_longest_chain_of_solves_waiting_on_each():
    #   a -> b -> c -> d, and a -> e (a diamond's join e -> d too)
    inputs = {"a": [], "b": ["a"], "c": ["b"], "e": ["a"], "d": ["c", "e"], "f": []}
    assert chain_lengths(inputs) == {"a": 3, "b": 2, "c": 1, "e": 1, "d": 0, "f": 0}


def test_the_small_amplitude_sweep_hands_out_its_chain_of_every_other_frequency_first():
    """2 to 10 Hz in 0.5 Hz steps, every other frequency first: 3 continues from 2, ..., 10 from 9 (8 after
    2 Hz), then 9.5 from 9 and 10: 9 solves wait on 2 Hz in a row; each frequency between two others waits on
    none."""
    cases = StudyPlan.make(default_task()).cases()
    chain = chain_lengths({case: continued_from(case, cases[:k]) for k, case in enumerate(cases)})
    small = {case.frequency: chain[case] for case in cases if case.group == "small_amplitude"}
    assert small[2.0] == 9 and small[10.0] == 1 and small[9.5] == 0
    assert all(small[f] > small[f + 1.0] for f in (2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0))  # down the chain
    assert all(small[f] == 0 for f in (2.5, 3.5, 4.5, 5.5, 6.5, 7.5, 8.5))
    assert max(chain.values()) < min(SWEEP - OTHERS, STEADY_CHAIN - SWEEP)  # a tier outranks any chain below it


@pytest.mark.slow
def test_the_local_scheduler_hands_a_task_out_only_to_a_free_worker_and_forks_its_workers():
    """Dask's worker-saturation of 1 (not its 1.1): a single-threaded worker holds no task beyond the one it runs,
    so a solve submitted later with a higher priority goes to the next worker free. The effect, measured on a
    chain of high-priority tasks submitted one after another among 30 others (docs/OPTIMIZATION.md): 8.1-8.7 s
    of waiting at 1, 14.6 s at 1.1. And the workers are the forkserver's children (population/forkserver.py)."""
    import psutil

    from finger_tap.population.runner import dask_client

    with dask_client(2) as client:
        saturation = client.run_on_scheduler(lambda dask_scheduler: dask_scheduler.WORKER_SATURATION)
        parents = set(client.run(os.getppid).values())
    assert saturation == 1.0
    [parent] = parents  # one process forked both, a child of this one running multiprocessing's forkserver
    assert psutil.Process(parent).ppid() == os.getpid() and "forkserver" in " ".join(psutil.Process(parent).cmdline())
