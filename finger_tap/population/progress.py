"""A progress bar with the time left, for subjects finishing in any order on many workers."""

from __future__ import annotations

import sys
import time
from typing import TextIO

from finger_tap.optim.schedule import duration


class Progress:
    """``[####----] 37/90 subjects, 12.3 min elapsed, about 17 min left``: redrawn in place on a terminal,
    one line per subject otherwise. The time left is the subjects left over this session's completion rate."""

    WIDTH = 30

    def __init__(self, total: int, done: int, stream: TextIO = sys.stderr):
        self.total, self.done, self.stream = total, done, stream
        self.started, self.start_done = time.monotonic(), done
        self.tty = stream.isatty()

    def line(self) -> str:
        elapsed = time.monotonic() - self.started
        fill = int(self.WIDTH * self.done / self.total) if self.total else self.WIDTH
        finished_here = self.done - self.start_done
        left = (f", about {duration(elapsed / finished_here * (self.total - self.done))} left"
                if finished_here and self.done < self.total else "")
        return (f"[{'#' * fill}{'-' * (self.WIDTH - fill)}] {self.done}/{self.total} subjects, "
                f"{duration(elapsed)} elapsed{left}")

    def advance(self, note: str = "") -> None:
        """One more subject finished; ``note`` says what it found."""
        self.done += 1
        if self.tty:
            self.stream.write(f"\r\033[K{self.line()}  {note}")
            if self.done == self.total:
                self.stream.write("\n")
        else:
            self.stream.write(f"{self.line()}  {note}\n")
        self.stream.flush()
