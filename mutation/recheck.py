"""Each survivor of a mutation run, applied again against today's tests: killed now, or still alive.

After tests are added for a run's survivors, this says which of them the new tests kill, without
re-running the whole module: each survivor's diff (from build/mutation/<name>/survivors.md) is
patched into a copy of the tracked tree under build/mutation/recheck-<name>/, the module's tests
(``MODULES`` in run.py) run against it the way run.py runs them, and the patch is taken back out.

    python mutation/recheck.py NAME [--survivors FILE]
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path

from run import COMPILED, MODULES, OUT, SURVIVOR, copy_tree, test_command


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("name", choices=sorted(MODULES))
    parser.add_argument("--survivors", type=Path, help="default: build/mutation/NAME/survivors.md")
    args = parser.parse_args()
    survivors = SURVIVOR.findall((args.survivors or OUT / args.name / "survivors.md").read_text())
    tree = OUT / f"recheck-{args.name}"
    copy_tree(tree)
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    if args.name not in COMPILED:
        env["NUMBA_DISABLE_JIT"] = "1"
    command = test_command(MODULES[args.name][1])
    if subprocess.run(command, cwd=tree, env=env, capture_output=True).returncode:
        sys.exit(f"the tests fail in {tree} before any mutant: fix them first")
    alive = []
    for title, diff in survivors:
        if subprocess.run(["patch", "-p1", "-s", "--dry-run"], input=diff, text=True, cwd=tree,
                          capture_output=True).returncode:
            print(f"does not apply to today's module: {title}", flush=True)
            continue
        subprocess.run(["patch", "-p1", "-s"], input=diff, text=True, cwd=tree, check=True, capture_output=True)
        try:
            with_cache = {**env, "NUMBA_CACHE_DIR": str(tree / ".numba-mutant")}
            tests = subprocess.run(command, cwd=tree, env=with_cache, capture_output=True, timeout=600)
            killed = tests.returncode != 0
        except subprocess.TimeoutExpired:
            killed = True
        finally:
            subprocess.run(["patch", "-p1", "-s", "-R"], input=diff, text=True, cwd=tree, check=True,
                           capture_output=True)
            shutil.rmtree(tree / ".numba-mutant", ignore_errors=True)
        print(f"{'killed' if killed else 'ALIVE'}: {title}", flush=True)
        if not killed:
            alive.append(title)
            print("\n".join(f"    {line}" for line in diff.splitlines()
                            if line[:1] in "+-" and not line.startswith(("+++", "---"))), flush=True)
    print(f"{len(survivors)} survivors, {len(alive)} alive against today's tests")


if __name__ == "__main__":
    main()
