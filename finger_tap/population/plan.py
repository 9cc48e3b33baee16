"""A population run's plan (run.json) and resuming it: the same plan, the finished subjects skipped.

run.json holds everything that decides the results: the space, the base plant and task, the
solve and search budgets, the method, samples and seed, and the SHA-256 of the sample drawn. An
output folder that already holds a run is only continued with ``--resume`` and only when its
plan is this one; otherwise the command stops before any work, naming what differs.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from finger_tap import __version__
from finger_tap.errors import InputError
from finger_tap.optim.records import write_json
from finger_tap.population.sampling import Design
from finger_tap.population.subject import Problem, Subject, describe
from finger_tap.population.table import finished_subjects

RUN_FILE = "run.json"


def plan_document(problem: Problem, design: Design, quick: bool) -> dict[str, Any]:
    """What run.json holds."""
    return {"finger_tap": __version__, "method": design.method, "samples": design.samples, "seed": design.seed,
            "subjects": design.subjects, "sample_sha256": design.digest(), "quick": quick, **describe(problem)}


def subjects(problem: Problem, design: Design) -> list[Subject]:
    """The paper's subject (index -1, every parameter at its reference), then the design's rows in order."""
    names = problem.space.names
    rows = [Subject(i, "sample", dict(zip(names, map(float, row), strict=True))) for i, row in enumerate(design.matrix)]
    return [Subject(-1, "paper", problem.space.reference_values()), *rows]


def open_run(out: Path, plan: dict[str, Any], resume: bool) -> set[int]:
    """The subjects already finished in ``out`` (none for a new run); writes run.json for a new run.

    A folder holding another run, or a run without ``resume``, is an :class:`InputError`.
    """
    path = out / RUN_FILE
    normalized = json.loads(json.dumps(plan))
    if path.exists():
        try:
            stored = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise InputError(f"{path}: not a population run file ({exc}); choose another --out") from None
        if not isinstance(stored, dict):
            raise InputError(f"{path}: not a population run file; choose another --out")
        done = finished_subjects(out)
        if not resume and done:
            total = stored.get("subjects")
            of = f" of {total + 1}" if isinstance(total, int) else ""
            raise InputError(f"{out} already holds a population run ({len(done)}{of} subjects done, the paper's "
                             "included): pass --resume to continue it, or choose another --out")
        changed = sorted(k for k in set(stored) | set(normalized) if stored.get(k) != normalized.get(k))
        if changed:
            raise InputError(f"{path} holds a run with another plan (differs in: {', '.join(changed)}); "
                             "--resume continues only the same run: choose another --out")
        return done
    if finished_subjects(out):
        raise InputError(f"{out} holds subject files but no {RUN_FILE}: choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    write_json(path, normalized)
    return set()
