"""After the subjects: subjects.parquet, summary.json, the figures and POPULATION.md."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pyarrow.compute as pc

from finger_tap.optim.records import write_json
from finger_tap.population import figures, report
from finger_tap.population.analysis import outcome, summarize
from finger_tap.population.sampling import Design
from finger_tap.population.space import ParameterSpace
from finger_tap.population.table import read_parts, write_table

SUMMARY = "summary.json"
SESSIONS = "sessions.jsonl"
REPORT = "POPULATION.md"


def add_session(out: Path, session: dict[str, Any]) -> None:
    """Append one session's timing, load average (start, end) and workers' warm-up to sessions.jsonl."""
    with (out / SESSIONS).open("a") as f:
        f.write(json.dumps(session) + "\n")


def sessions(out: Path) -> list[dict[str, Any]]:
    """Every session that ran subjects in ``out``, in order."""
    path = out / SESSIONS
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.exists() else []


def finish(out: Path, space: ParameterSpace, design: Design, run: dict[str, Any]) -> dict:
    """Every output from the parts on disk; summary.json also lists the sessions that ran them."""
    table = read_parts(out, space.names)
    write_table(out, table)
    lowest, highest = run["search"]["lowest"], run["search"]["highest"]
    summary = summarize(space, design, table, lowest, highest)
    doc = {"run": {k: run[k] for k in ("method", "samples", "seed", "subjects", "quick", "sample_sha256")},
           "sessions": sessions(out), **summary}
    write_json(out / SUMMARY, doc)
    samples = table.filter(pc.equal(table.column("role"), "sample")).sort_by("subject")
    y = outcome(samples, lowest, highest)
    paper = summary.get("paper_subject", {}).get("f_max")
    names = {"Distribution of f_max": "population_fmax_histogram.png",
             "f_max against each parameter": "population_fmax_vs_parameters.png",
             "Sensitivity of f_max": "population_sensitivity.png"}
    figures.figure_histogram(y, paper, out / names["Distribution of f_max"])
    figures.figure_scatter(space, design.matrix, y, paper, out / names["f_max against each parameter"])
    figures.figure_indices(summary["sensitivity"], summary["spearman"], summary["ranking"],
                           out / names["Sensitivity of f_max"])
    report.write(summary, run, names, out / REPORT)
    return doc
