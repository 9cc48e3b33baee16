"""`make mutation`: cosmic-ray over the core modules, each against its fast tests, in a copy of the tree.

Not part of CI (CPU heavy: a mutant costs a pytest start, 2 to 6 s). Each module runs in its own
copy of the tracked files under build/mutation/<name>/ (cosmic-ray rewrites the module on disk),
with numba's compiler off (``NUMBA_DISABLE_JIT=1``: a mutated module is never hidden behind a
stale compiled cache of its callers, and the fast tests need no compilation), except for the
modules in :data:`COMPILED`, whose mutants each compile into an empty cache. Operators that only
make float arithmetic raise are left out (mutation/operators.toml says which and why); ``--sample
N`` keeps a seeded random N of each module's mutants. The survivors, with their diffs, go to
build/mutation/<name>/survivors.md as each module ends, and all of the run's to build/mutation/survivors.md;
the counts are printed.

    python mutation/run.py [--sample N] [--only muscle,criteria]
"""

from __future__ import annotations

import argparse
import os
import random
import re
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

from cosmic_ray.work_db import WorkDB, use_db
from cosmic_ray.work_item import TestOutcome, WorkerOutcome, WorkResult

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "build" / "mutation"


def properties(*names: str) -> tuple[str, ...]:
    """Node ids of property tests in test/test_properties.py."""
    return tuple(f"test/test_properties.py::test_{n}" for n in names)


#: name -> (module, the tests that must kill its mutants)
MODULES = {
    "muscle": ("finger_tap/model/muscle.py", ("test/test_muscle.py", *properties(
        "tendon_force_never_falls_and_its_slope_bounds_each_step", "fibre_velocity_rises_with_force_continuously",
        "fibre_velocity_has_the_sign_of_force_above_isometric"), *(f"test/test_sensitivity.py::test_{t}" for t in (
            "clamp_slope_is_the_branch_taken", "active_force_length_slope", "fiber_velocity_partials",
            "fiber_velocity_partials_at_isometric_are_the_shortening_branch", "activation_rate_partials",
            "contraction_partials", "static_fiber_length_slope_by_implicit_function_theorem",
            "derivative_partials_are_the_state_jacobian")))),
    "dynamics": ("finger_tap/model/dynamics.py", ("test/test_dynamics.py", "test/test_convergence.py",
                                                  "test/test_sensitivity.py::test_derivative_partials_are_the_state_jacobian")),
    "excitation": ("finger_tap/model/excitation.py", ("test/test_excitation.py",
                                                      *properties("the_paper_and_linear_forms_are_one_series"))),
    "criteria": ("finger_tap/optim/criteria.py", ("test/test_optim_criteria.py", "test/test_optim_report.py")),
    "report": ("finger_tap/optim/report.py", ("test/test_optim_report.py",)),
    "messages": ("finger_tap/ros/messages.py", ("test/test_nodes_messages.py", *properties(
        "excitation_stream_round_trip", "joint_stream_round_trip", "muscle_stream_round_trip", "cost_round_trip",
        "coefficients_round_trip"))),
    "bag_metadata": ("finger_tap/io/bag_metadata.py", ("test/test_mcap_bag.py", "test/test_bag_metadata.py")),
}
#: Modules whose tests simulate whole motions: compiled (pure Python would take minutes a mutant), each mutant
#: with an empty numba cache of its own, so that no caller's cached machine code hides the mutant.
COMPILED = {"dynamics"}
TIMEOUT_S = 180.0


def copy_tree(to: Path) -> None:
    """The tracked and new, not ignored, files of the work tree, copied to ``to``."""
    shutil.rmtree(to, ignore_errors=True)
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT, check=True,
                           capture_output=True).stdout.decode().split("\0")
    for name in filter(None, files):
        if (ROOT / name).is_file():
            (to / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, to / name)


def test_command(tests: tuple[str, ...]) -> list[str]:
    """The pytest run that must fail for a mutant to count as killed (stops at the first failure)."""
    return [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests]


#: One survivor in survivors.md: its place and operator, then its diff (as :func:`tally` writes it).
SURVIVOR = re.compile(r"### (\S+ \S+)\n\n```diff\n(?:--- mutation diff ---\n)?(.*?)\n```\n", re.S)


def config(module: str, tests: tuple[str, ...], compiled: bool) -> str:
    """The cosmic-ray session config for ``module`` against ``tests`` (run from the tree's copy)."""
    command = " ".join(test_command(tests))
    if compiled:
        command = (f"bash -c 'cache=$(mktemp -d); env -u NUMBA_DISABLE_JIT NUMBA_CACHE_DIR=$cache {command}; "
                   "status=$?; rm -rf $cache; exit $status'")
    return (f'[cosmic-ray]\nmodule-path = "{module}"\ntimeout = {TIMEOUT_S}\nexcluded-modules = []\n'
            f'test-command = "{command}"\n\n[cosmic-ray.distributor]\nname = "local"\n')


def sample(session: Path, keep: int, seed: int = 16) -> None:
    """Mark all but a seeded random ``keep`` of the pending mutants as skipped."""
    with use_db(str(session), WorkDB.Mode.open) as db:
        pending = sorted(item.job_id for item in db.pending_work_items)
        chosen = set(random.Random(seed).sample(pending, min(keep, len(pending))))
        db.set_multiple_results([j for j in pending if j not in chosen],
                                WorkResult(output="not sampled", worker_outcome=WorkerOutcome.SKIPPED))


def tally(session: Path) -> tuple[Counter, list[str]]:
    """Counts of killed, survived, timeout and incompetent mutants, and each survivor as Markdown."""
    counts: Counter = Counter()
    survivors = []
    with use_db(str(session), WorkDB.Mode.open) as db:
        for item, result in db.completed_work_items:
            if result.worker_outcome == WorkerOutcome.SKIPPED:
                continue
            if result.output == "timeout":  # cosmic-ray counts a timeout as killed
                counts["timeout"] += 1
            elif result.test_outcome == TestOutcome.SURVIVED:
                counts["survived"] += 1
                m = item.mutations[0]
                survivors.append(f"### {m.module_path}:{m.start_pos[0]} {m.operator_name}\n\n```diff\n"
                                 f"{result.diff}\n```\n")
            else:
                counts[(result.test_outcome or result.worker_outcome).value] += 1
    return counts, survivors


def run(name: str, keep: int) -> tuple[Counter, list[str]]:
    module, tests = MODULES[name]
    tree = OUT / name
    copy_tree(tree)
    (tree / "cosmic-ray.toml").write_text(config(module, tests, name in COMPILED))
    session = tree / "session.sqlite"
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1", "PYTHONDONTWRITEBYTECODE": "1"}
    subprocess.run([Path(sys.executable).parent / "cosmic-ray", "init", "cosmic-ray.toml", session.name],
                   cwd=tree, check=True, env=env)
    subprocess.run([Path(sys.executable).parent / "cr-filter-operators", session.name,
                    str(ROOT / "mutation" / "operators.toml")], cwd=tree, check=True, env=env)
    if keep:
        sample(session, keep)
    subprocess.run(["nice", "-n", "15", Path(sys.executable).parent / "cosmic-ray", "exec", "cosmic-ray.toml",
                    session.name], cwd=tree, check=True, env=env)
    return tally(session)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sample", type=int, default=0, help="mutants per module, seeded (0: all)")
    parser.add_argument("--only", default=",".join(MODULES), help="comma-separated module names")
    args = parser.parse_args()
    lines = []
    for name in args.only.split(","):
        counts, survivors = run(name, args.sample)
        tested = sum(counts.values())
        score = counts["killed"] / tested if tested else float("nan")
        print(f"{name}: {tested} mutants, {dict(counts)}, score {score:.0%}", flush=True)
        part = [f"## {name} ({MODULES[name][0]}): {dict(counts)}\n", *survivors]
        (OUT / name / "survivors.md").write_text("\n".join(part))
        lines += part
    (OUT / "survivors.md").write_text("\n".join(lines))
    print(f"survivors: {OUT / 'survivors.md'}")


if __name__ == "__main__":
    main()
