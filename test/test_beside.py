"""The study's worker threads (:class:`~finger_tap.optim.beside.Beside`): items taken in order in the taking thread,
the worker's exception raised there, and leaving early keeps what finished and stops the worker.

The items are plain numbers: what is tested is the hand-over between threads, which is the same whatever the
worker computes (the study's real parts beside each other: test_parametrization, test_study_quick).
"""

import threading

import pytest

from finger_tap.optim.beside import Beside


def test_items_are_computed_in_the_worker_and_taken_in_order_in_the_taking_thread():
    computed_in, taken = set(), []

    def produce():
        for k in range(50):
            computed_in.add(threading.get_ident())
            yield k

    with Beside(produce, lambda k: taken.append((k, threading.get_ident())), "test") as beside:
        pass
    assert [k for k, _ in taken] == list(range(50))
    assert {ident for _, ident in taken} == {threading.get_ident()}
    assert computed_in and threading.get_ident() not in computed_in
    assert beside.collect()  # ended, every item taken


def test_the_workers_exception_is_raised_where_the_items_are_taken():
    def produce():
        yield 1
        raise ValueError("no steady cycle")

    taken = []
    with pytest.raises(ValueError, match="no steady cycle"), Beside(produce, taken.append, "test"):
        pass
    assert taken == [1]


def test_leaving_early_keeps_the_finished_items_and_stops_the_worker_after_its_current_one():
    second_started, release = threading.Event(), threading.Event()
    computed = []

    def produce():
        for k in (1, 2, 3):
            if k == 2:
                second_started.set()
                release.wait()
            computed.append(k)
            yield k

    taken = []
    with pytest.raises(KeyboardInterrupt), Beside(produce, taken.append, "test") as beside:
        second_started.wait()  # item 1 is finished and handed over; item 2 is being computed
        raise KeyboardInterrupt
    assert taken == [1]  # taken on the way out, without waiting for item 2
    release.set()
    beside.join()
    assert computed == [1, 2]  # item 2 finished after the interruption and was dropped; item 3 never started
    assert taken == [1]
