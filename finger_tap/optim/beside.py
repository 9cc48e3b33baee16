"""Work of the study run in a worker thread beside the main thread's, its results taken over in the main thread.

The study's parts are CPU-bound and, one after another, leave part of the second core idle
(the Fourier solves keep 1.3 cores busy on average, IPOPT one). IPOPT and the compiled passes
release the GIL, so a part that needs nothing of the one running can run beside it.
:class:`Beside` runs a part's iterator in one worker thread; each item it yields (a finished
solve) is *taken* (added to the study's results, written to study.json, said) in the thread
that calls :meth:`Beside.collect`, in the order produced. So nothing shared is touched by two
threads, and a part run beside another is the same, record for record, as one run after it.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Iterator
from typing import Generic, TypeVar

T = TypeVar("T")

_END = object()


class Beside(Generic[T]):
    """The items of ``produce()``, computed in one worker thread named ``name``, each passed to ``take`` by
    :meth:`collect` (a context manager).

    Leaving the ``with`` block normally takes every item, waiting for the worker; leaving it by an
    exception (Ctrl-C) stops the worker after the item it is computing (which is dropped: a solve
    cannot be interrupted, it ends by itself in seconds) and takes the items already finished.
    An exception in the worker is raised again by :meth:`collect`, in the taking thread.
    """

    def __init__(self, produce: Callable[[], Iterator[T]], take: Callable[[T], None], name: str):
        self._take = take
        self._items: queue.Queue = queue.Queue()
        self._stop = threading.Event()
        self._ended = False
        self._thread = threading.Thread(target=self._run, args=(produce,), name=name)
        self._thread.start()

    def _run(self, produce: Callable[[], Iterator[T]]) -> None:
        try:
            for item in produce():
                if self._stop.is_set():
                    return
                self._items.put((True, item))
        except BaseException as exc:  # handed to the taking thread
            self._items.put((False, exc))
        finally:
            self._items.put(_END)

    def _next(self, wait: bool) -> tuple[bool, object] | None:
        """The worker's next entry (finished, item or exception), waiting for it if ``wait``; None when none is
        ready or the worker has ended."""
        if self._ended:
            return None
        try:
            entry = self._items.get(block=wait)
        except queue.Empty:
            return None
        if entry is _END:
            self._ended = True
            return None
        return entry

    def collect(self, *, wait: bool = False) -> bool:
        """Take the items finished so far (with ``wait``: all of them, until the worker ends); returns whether the
        worker has ended and every item is taken."""
        while (entry := self._next(wait)) is not None:
            finished, value = entry
            if not finished:
                self._ended = True
                raise value
            self._take(value)
        return self._ended

    def join(self) -> None:
        """Wait until the worker thread has ended (after leaving the block early: its last item is dropped)."""
        self._thread.join()

    def __enter__(self) -> Beside[T]:
        return self

    def __exit__(self, kind, *_) -> None:
        if kind is None:
            self.collect(wait=True)
            return
        self._stop.set()
        while (entry := self._next(wait=False)) is not None and entry[0]:  # finished before the exception
            self._take(entry[1])
