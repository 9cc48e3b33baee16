"""The two forms of a recording: a rosbag2 bag directory, as ``ros2 bag record -s mcap -o DIR`` makes it, or a bare
``.mcap`` file.

A bag directory ``DIR`` holds ``DIR/metadata.yaml`` (rosbag2's ``rosbag2_bagfile_information``:
per-topic counts with their offered QoS, the time span, the storage file) and ``DIR/DIR_0.mcap``.
Like ``ros2 bag record``, the writer refuses a directory that exists and is not empty. An output
whose name ends in ``.mcap`` is a bare file (its own ``rosbag2`` metadata record says the same).
Readers accept either (:meth:`BagLayout.for_input`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from finger_tap.errors import InputError

if TYPE_CHECKING:
    from finger_tap.io.bag_metadata import BagSummary

METADATA_FILE = "metadata.yaml"


@dataclass(frozen=True)
class BagLayout:
    """Where a recording's files are: the .mcap and, for a bag directory, its metadata.yaml (else None)."""

    root: Path  #: what the user names: the directory, or the .mcap file
    mcap: Path
    metadata: Path | None

    @property
    def is_directory(self) -> bool:
        return self.metadata is not None

    @classmethod
    def for_output(cls, output: str | os.PathLike) -> BagLayout:
        """The layout to write at ``output``: a bare file if it ends in ``.mcap``, else a bag directory."""
        root = Path(output)
        if root.suffix == ".mcap":
            if root.is_dir():
                raise InputError(f"{root}: is a directory, expected an .mcap file")
            return cls(root, root, None)
        if root.exists() and not root.is_dir():
            raise InputError(f"{root}: is a file; a bag directory is written where nothing exists yet "
                             "(or name an .mcap file)")
        if root.is_dir() and any(root.iterdir()):
            raise InputError(f"{root}: output folder already exists and is not empty (as ros2 bag record, "
                             "finger_tap does not write into an existing bag)")
        return cls(root, root / f"{root.name}_0.mcap", root / METADATA_FILE)

    @classmethod
    def for_input(cls, path: str | os.PathLike) -> BagLayout:
        """The layout of an existing recording: a bag directory (its metadata.yaml names the .mcap; without
        one, the directory's single .mcap) or an .mcap file."""
        root = Path(path)
        if root.is_file():
            return cls(root, root, None)
        if not root.is_dir():
            raise InputError(f"no such file or bag directory {str(root)!r}")
        metadata = root / METADATA_FILE
        files: list[Path] = []
        if metadata.is_file():
            info = read_metadata_yaml(metadata)
            names = info.get("relative_file_paths") or [f.get("path") for f in info.get("files") or []]
            files = [root / str(n) for n in names if n]
        if not files:
            files = sorted(root.glob("*.mcap"))
        if not files:
            raise InputError(f"{root}: a directory with no .mcap file (and no metadata.yaml naming one)")
        if len(files) > 1:
            raise InputError(f"{root}: a bag split into {len(files)} files; finger_tap reads single-file bags")
        return cls(root, files[0], metadata if metadata.is_file() else None)

    def create(self) -> None:
        """Make the folders the files go in."""
        self.mcap.parent.mkdir(parents=True, exist_ok=True)

    def write_metadata(self, summary: BagSummary) -> None:
        """Write ``metadata.yaml`` (bag directory only), replacing it atomically."""
        if self.metadata is None:
            return
        text = summary.metadata_yaml()
        partial = self.metadata.with_name(f".{self.metadata.name}.partial")
        try:
            partial.write_text(text)
            os.replace(partial, self.metadata)
        except OSError:
            partial.unlink(missing_ok=True)
            raise


def read_metadata_yaml(path: Path) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of a metadata.yaml ({} if it has none)."""
    try:
        parsed = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: unreadable bag metadata ({str(exc).splitlines()[0]})") from None
    info = parsed.get("rosbag2_bagfile_information") if isinstance(parsed, dict) else None
    return info if isinstance(info, dict) else {}
