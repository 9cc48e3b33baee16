"""Reading a YAML file given by a user: every way it can fail is one clear error naming the file.

Numbers are read as YAML 1.2 (and ROS 2's rcl) reads them: ``1.0e12`` and ``5e-4`` are floats,
where PyYAML's YAML 1.1 rules would read ``1.0e12`` (no exponent sign) as a string.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import yaml

from finger_tap.errors import InputError

#: Largest YAML file read, bytes (parameter and coefficient files are a few kB).
MAX_BYTES = 16 * 1024 * 1024


class Loader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2 floats (an exponent without a sign, no dot needed: 1e12, 1.0e12)."""


Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                |[-+]?\.(?:inf|Inf|INF)
                |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def read_yaml(path: str | Path, what: str, error: type[InputError] = InputError) -> Any:
    """The document of a YAML file; ``what`` names it in messages ("parameter file", "coefficient file")."""
    path = Path(path)
    if not path.is_file():
        raise error(f"{what} not found: {path}" + (" (a directory)" if path.is_dir() else ""))
    try:
        if path.stat().st_size > MAX_BYTES:
            raise error(f"{path}: {path.stat().st_size} bytes, too large for a {what} (at most {MAX_BYTES})")
        return yaml.load(path.read_text(), Loader=Loader)
    except UnicodeDecodeError:
        raise error(f"{path}: not a text file (expected a YAML {what})") from None
    except yaml.YAMLError as exc:
        raise error(f"{path}: malformed YAML: {str(exc).splitlines()[0]}") from None
    except OSError as exc:
        raise error(f"{path}: cannot read: {exc.strerror}") from None


def is_number(value: Any) -> bool:
    """Whether a value read from a file is a number (an int or a float, not a bool)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def finite_number(value: Any, where: str, error: type[InputError] = InputError) -> float:
    """``value`` as a float, or ``error`` saying that ``where`` must be a finite number."""
    if not is_number(value) or not math.isfinite(value):
        raise error(f"{where} must be a finite number, got {value!r}")
    return float(value)
