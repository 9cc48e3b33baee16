"""Argument helpers shared by the subcommands."""

from __future__ import annotations

import argparse
import math

from finger_tap.errors import InputError
from finger_tap.model import Parameters, load_parameters


def add_params_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--params", metavar="P.yaml", default=None,
        help="ROS 2 parameter file of the model (default: the installed config/finger.yaml)",
    )


def parameters_from(args: argparse.Namespace) -> Parameters:
    """The validated parameters named by ``--params`` (or the installed defaults)."""
    return load_parameters(args.params)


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
