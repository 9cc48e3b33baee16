"""``finger-tap study``: the paper's full study, resumable, with figures and REPORT.md."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from finger_tap.commands.common import add_params_argument, parameters_from


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "study",
        help="run the paper's study (sweeps, sensitivities, frequency response) and write a report",
        description="Optimize every case of the study (frequency sweep, 50 %% mass, small amplitude, specific "
                    "tension), writing study.json after each (Ctrl-C keeps what is done; a rerun resumes), then "
                    "the activation frequency response, figures and REPORT.md.",
    )
    add_params_argument(p)
    p.add_argument("--out", default="results", metavar="DIR", help="output directory (default: results/)")
    p.add_argument("--quick", action="store_true", help="few cases, small budgets (CI: whole pipeline in minutes)")
    p.add_argument("--max-frequency", type=float, default=7.5, metavar="HZ",
                   help="last frequency of the sweep, Hz (default 7.5; 10 extends it)")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="seed of the global search (default 0)")
    p.add_argument("--rrd", metavar="FILE.rrd", help="also write every case's Rerun views (one recording per case)")
    p.add_argument("--report-only", action="store_true",
                   help="solve nothing: redo the frequency response, figures and REPORT.md from DIR/study.json")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from finger_tap.errors import InputError
    from finger_tap.optim.study import StudyPlan, run_cases
    from finger_tap.optim.study_outputs import finish

    if args.seed < 0:
        raise InputError(f"--seed must be a non-negative integer, got {args.seed}")
    base = parameters_from(args)
    plan = StudyPlan.make(base, quick=args.quick, max_frequency=args.max_frequency, seed=args.seed)
    out = Path(args.out)
    if args.report_only:
        path = out / "study.json"
        try:
            document = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise InputError(f"--report-only needs a readable {path}: {exc}") from None
        finish(base, document, out, print)
        return 0
    out.mkdir(parents=True, exist_ok=True)

    def say(line: str) -> None:
        print(line, flush=True)

    try:
        document = run_cases(base, plan, out / "study.json", say)
    except KeyboardInterrupt:
        print(f"interrupted: finished cases are in {out / 'study.json'}; rerun to resume", file=sys.stderr)
        raise
    finish(base, document, out, say)
    if args.rrd:
        from finger_tap.io.rerun_views import save_rrds
        from finger_tap.io.runs import runs_from_study

        say(f"Rerun views -> {save_rrds(runs_from_study(base, document), args.rrd)}")
    return 0
