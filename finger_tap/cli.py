"""The ``finger-tap`` command: one console script, one subcommand per job.

Each subcommand lives in ``finger_tap.commands.<name>`` and provides ``HELP`` (one line),
``DESCRIPTION``, ``configure(parser)`` (its arguments) and ``run(args)``. Bad input
(:class:`~finger_tap.errors.InputError`) exits with status 2 and a one-line message; a fault of
the machine met on the way (a full disk) with status 1 and one line.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from finger_tap import __version__
from finger_tap.errors import InputError
from finger_tap.shutdown import freeze_for_exit

#: Subcommands, in the order ``--help`` lists them.
COMMANDS = ("simulate", "replay", "optimize", "study", "population", "bringup")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="finger-tap",
        description="Musculoskeletal simulation and optimal control of rapid index-finger tapping.",
    )
    parser.add_argument("--version", action="version", version=f"finger-tap {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        module = importlib.import_module(f"finger_tap.commands.{name}")
        command = sub.add_parser(name, help=module.HELP, description=module.DESCRIPTION)
        module.configure(command)
        command.set_defaults(func=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"finger-tap {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # the machine, not the input: a disk that fills up, a file removed underneath
        where = f" ({exc.filename})" if exc.filename else ""
        print(f"finger-tap {args.command}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"finger-tap {args.command}: interrupted", file=sys.stderr)
        return 130


def entry() -> None:
    """The console script: :func:`main`, then the process ends, without deallocating what it imported
    (:func:`~finger_tap.shutdown.freeze_for_exit`; every command has closed its files when it returns)."""
    status = main()
    freeze_for_exit()
    sys.exit(status)


if __name__ == "__main__":
    entry()
