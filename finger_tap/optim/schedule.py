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
from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, TypeVar

from finger_tap.optim.records import StudyResults

#: Priority tiers of the study's solves (Dask hands the highest waiting one to a free worker): the steady-state
#: part's chain, one frequency after another, first; then the sweep, which the other Fourier cases, the orders and
#: the steady part continue from; then the rest. Within a tier a part adds :func:`chain_lengths`. Below every solve,
#: work for the report that needs none (the activation frequency response): it takes a worker's idle moments.
STEADY_CHAIN, SWEEP, OTHERS, REPORT_WORK = 20_000, 10_000, 0, -1

K = TypeVar("K", bound=Hashable)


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
    #: Dask's priority among the solves waiting for a worker (higher first): a tier (:data:`STEADY_CHAIN`,
    #: :data:`SWEEP`, :data:`OTHERS`) plus, within it, the longest chain of solves waiting on this one
    priority: int = OTHERS


class Part(Protocol):
    """A part of the study, as :func:`run_parts` drives it."""

    name: str  #: e.g. "Fourier cases"
    done: int  #: its solves already in the results when the run began (a resumed study's)

    def ready(self) -> list[Solve]:
        """The solves whose inputs are now in the results, each handed out once."""

    def left(self) -> int:
        """Solves not handed out yet (as far as the part knows them: the steady part decides as it goes)."""


def chain_lengths(inputs: Mapping[K, Sequence[K]]) -> dict[K, int]:
    """For each solve of a part, the longest chain of the part's solves that continue from it, directly or through
    others (0: none does); ``inputs`` maps each solve to those it continues from, listed before it.

    Handing out the solve with the longer chain first keeps a chain from being left for the end, where the
    solves along it would run one after another with the other workers idle (the small-amplitude sweep's every
    other frequency, 2 to 10 Hz, each continuing from the one below: 9 solves in a row).
    """
    length = {key: 0 for key in inputs}
    for key in reversed(list(inputs)):  # every solve after those it continues from
        for before in inputs[key]:
            length[before] = max(length[before], length[key] + 1)
    return length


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
