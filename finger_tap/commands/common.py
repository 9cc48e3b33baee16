"""Argument helpers shared by the subcommands: the problem from ``--params``, numbers, output paths."""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from finger_tap.errors import InputError
from finger_tap.model import Plant, load_plant
from finger_tap.model.parameter_file import read_parameter_file
from finger_tap.model.plant import plant_from_dict


def add_params_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--params", metavar="P.yaml", default=None,
        help="ROS 2 parameter file of the model and task (default: the installed config/finger.yaml)",
    )


def add_cluster_arguments(parser: argparse.ArgumentParser) -> None:
    """``--workers K`` or ``--scheduler ADDRESS``: where the Dask tasks run (checked by :func:`cluster_from`)."""
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, metavar="K",
                       help="local worker processes, one thread each (default: one per core)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="an existing Dask scheduler, e.g. tcp://10.0.0.5:8786 (its workers single-threaded, with "
                            "finger_tap installed)")


def cluster_from(args: argparse.Namespace) -> tuple[int | None, str | None]:
    """(workers, scheduler) of :func:`add_cluster_arguments`' flags, checked (at least one worker): the arguments of
    :func:`~finger_tap.population.runner.dask_client`."""
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be at least 1, got {args.workers}")
    return args.workers, args.scheduler


def plant_from(args: argparse.Namespace) -> Plant:
    """The validated plant of ``--params`` (or of the installed defaults)."""
    return load_plant(args.params)


def problem_from(args: argparse.Namespace):
    """(plant, task) of ``--params`` (or the installed defaults), each validated; the file is read once."""
    from finger_tap.optim.task import task_from_dict

    flat = read_parameter_file(args.params)
    source = args.params or "config/finger.yaml"
    return plant_from_dict(flat, source), task_from_dict(flat, source)


def positive(name: str, value: float | None) -> float | None:
    """``value`` if None or a positive finite number, else an :class:`InputError` naming ``name``."""
    if value is not None and not (math.isfinite(value) and value > 0):
        raise InputError(f"{name} must be a positive finite number, got {value!r}")
    return value


def finite(name: str, value: float | None) -> float | None:
    """``value`` if None or finite, else an :class:`InputError` naming ``name``."""
    if value is not None and not math.isfinite(value):
        raise InputError(f"{name} must be a finite number, got {value!r}")
    return value


def writable_file(flag: str, value: str | os.PathLike) -> Path:
    """An output file path checked before any work: its folder exists (or can be made) and takes a new file,
    and it is not a folder itself. An existing file will be replaced (the caller says so)."""
    path = Path(value)
    if path.is_dir():
        raise InputError(f"{flag} {path}: is a directory, expected a file")
    folder = path.parent
    existing = next((p for p in (folder, *folder.parents) if p.exists()), Path("."))
    if not existing.is_dir():
        raise InputError(f"{flag} {path}: {existing} is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise InputError(f"{flag} {path}: not writable")
    return path


def writable_folder(flag: str, value: str | os.PathLike) -> Path:
    """An output folder checked before any work: it is (or can be made) a writable folder."""
    path = Path(value)
    existing = next((p for p in (path, *path.parents) if p.exists()), Path("."))
    if not existing.is_dir():
        raise InputError(f"{flag} {path}: {existing} is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise InputError(f"{flag} {path}: not writable")
    return path
