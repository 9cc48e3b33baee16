"""`make bench` runs every ``benchmarks/bench_*.py``: each must import against today's package and have a main.

Benchmarks are not run in CI (their figures are wall-clock); what CI can check is that none of them
is broken by a change to the API it measures (bench_gradient imported a constant the solver had
dropped, and `make bench` stopped at it).
"""

import importlib
from pathlib import Path

import pytest

BENCHMARKS = sorted(p.stem for p in (Path(__file__).resolve().parents[1] / "benchmarks").glob("bench_*.py"))


def test_the_benchmarks_are_found():
    assert len(BENCHMARKS) >= 10, BENCHMARKS


@pytest.mark.parametrize("name", BENCHMARKS)
def test_a_benchmark_imports_and_has_a_main_and_a_title(name):
    module = importlib.import_module(f"benchmarks.{name}")
    assert callable(module.main)
    assert (module.__doc__ or "").strip(), f"{name} has no docstring: `make bench` prints its first line as the title"
