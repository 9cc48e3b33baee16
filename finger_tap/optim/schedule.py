"""Solves as Dask tasks, each submitted as soon as its inputs are done, each result taken here as it arrives.

A :class:`Part` (a part of the study) says which of its :class:`Solve` s are ready: those whose
inputs (the records they continue from) are in the results. :func:`run_parts` submits each
ready solve to the cluster at once and takes each result in this process as it arrives: the part
adds it to the results, and the results are written at once (study.json), so Ctrl-C keeps every
finished solve and a rerun resumes. Which parts, and why on processes: :mod:`~finger_tap.optim.study_run`.
"""

from __future__ import annotations

import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from finger_tap.optim.records import StudyResults


def duration(seconds: float) -> str:
    """``42 s``, ``12.5 min`` or ``3.2 h``: a time left or taken, s."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    return f"{seconds / 60:.1f} min" if seconds < 5400 else f"{seconds / 3600:.1f} h"


@dataclass(frozen=True, eq=False)
class Solve:
    """One solve of a part: ``function(*arguments)`` on a worker (a module-level function, its arguments
    picklable), its result handed to ``take`` in this process."""

    key: str  #: unique within the study, e.g. "sweep 2 Hz"
    label: str  #: what the progress line calls it
    function: Callable[..., Any]
    arguments: tuple
    take: Callable[[Any], str]  #: adds the result to the study's results; returns the line that says what it found
    #: Dask's priority among the solves waiting for a worker (higher first): the steady-state part's chain of
    #: solves highest, then the sweep's that everything continues from, so that neither is left for the end
    priority: int = 0


class Part(Protocol):
    """A part of the study, as :func:`run_parts` drives it."""

    name: str  #: e.g. "Fourier cases"
    done: int  #: its solves already in the results when the run began (a resumed study's)

    def ready(self) -> list[Solve]:
        """The solves whose inputs are now in the results, each handed out once."""

    def left(self) -> int:
        """Solves not handed out yet (as far as the part knows them: the steady part decides as it goes)."""


def run_parts(client, parts: Sequence[Part], results: StudyResults, path: Path, say: Callable[[str], None]) -> None:
    """Run every solve of ``parts`` on ``client``, each as soon as it is ready, writing ``path`` after each result.

    Says one line per finished solve (``[k/n] label, about T left``, then what it found) and one per part when
    its last solve is done. On any exception (Ctrl-C among them) the solves still running are cancelled and the
    exception goes on; every result taken is on disk. Raises RuntimeError if solves are left that can never be
    ready (their inputs are in no part).
    """
    from distributed import as_completed

    tag = uuid.uuid4().hex[:8]
    running: dict[Any, tuple[Solve, Part]] = {}
    finished = as_completed()
    taken = {part.name: 0 for part in parts}
    total_taken = 0
    already = sum(part.done for part in parts)
    if already:
        say(f"resuming {path}: {already} of {already + sum(part.left() for part in parts)} solves already done")
    start = time.perf_counter()

    def hand_out() -> None:
        for part in parts:
            for solve in part.ready():
                future = client.submit(solve.function, *solve.arguments, key=f"finger-tap-study-{tag}-{solve.key}",
                                       priority=solve.priority, pure=False)
                running[future] = (solve, part)
                finished.add(future)

    try:
        hand_out()
        for future in finished:
            solve, part = running.pop(future)
            result = future.result()
            future.release()
            found = solve.take(result)
            results.write(path)
            taken[part.name] += 1
            total_taken += 1
            left = len(running) + sum(p.left() for p in parts)
            elapsed = time.perf_counter() - start
            eta = f", about {duration(elapsed / total_taken * left)} left" if left else ""
            say(f"[{already + total_taken}/{already + total_taken + left}] {solve.label}{eta}")
            say(f"    {found}")
            if part.left() == 0 and not any(p is part for _, p in running.values()):
                say(f"{part.name}: {taken[part.name]} solves, the last {elapsed:.0f} s into the study")
            hand_out()
    except BaseException:
        client.cancel(list(running))
        raise
    blocked = [part.name for part in parts if part.left()]
    if blocked:
        raise RuntimeError(f"solves of {', '.join(blocked)} wait for records no part solves")
    if total_taken:
        say(f"study: {total_taken} solves in {time.perf_counter() - start:.0f} s")
