"""The optimizer's live cost: J1, J2 and J over the last cycles of the streamed motion (MODEL.md section 6).

ROS-free: the optimizer node feeds it the samples it takes from ``joint_states``,
``desired_joint_states`` and ``muscle_states``. Histories are fixed-size numpy buffers,
so a cost over the last few cycles reads a contiguous slice instead of converting a
minute of samples each time (which, at 1 kHz, cost more than the messages themselves).
"""

from __future__ import annotations

import numpy as np

from finger_tap.optim.task import Task

#: Samples kept per stream (60 s at 1 kHz).
HISTORY = 60_000


class StreamHistory:
    """The last ``capacity`` rows of a stream of fixed-width float rows, readable as one array.

    Memory is bounded by 2 ``capacity`` rows; the buffer grows by doubling up to that, so a
    short stream costs little.
    """

    def __init__(self, capacity: int, width: int, dtype: type = float):
        self._buffer = np.empty((min(2 * capacity, 1024), width), dtype=dtype)
        self._capacity = capacity
        self._end = 0
        self.appended = 0  #: rows appended in all

    def append(self, *row: float) -> None:
        """Add one row (``width`` numbers); the oldest is forgotten once ``capacity`` are kept."""
        if self._end == self._buffer.shape[0]:
            if self._buffer.shape[0] < 2 * self._capacity:  # grow
                grown = np.empty((min(2 * self._buffer.shape[0], 2 * self._capacity), self._buffer.shape[1]),
                                 dtype=self._buffer.dtype)
                grown[: self._end] = self._buffer
                self._buffer = grown
            else:  # full: keep the newest half, at the front (amortized O(1))
                self._buffer[: self._capacity] = self._buffer[self._end - self._capacity : self._end]
                self._end = self._capacity
        self._buffer[self._end] = row
        self._end += 1
        self.appended += 1

    @property
    def rows(self) -> np.ndarray:
        """The kept rows, oldest first (a view: copy it to keep it)."""
        return self._buffer[max(0, self._end - self._capacity) : self._end]

    @property
    def dropped(self) -> int:
        """Rows forgotten so far."""
        return max(0, self.appended - self._capacity)

    def __len__(self) -> int:
        return min(self._end, self._capacity)


class LiveCost:
    """Streams of (stamp ns, theta rad), (stamp ns, theta_d rad) and a_f^2 + a_e^2 (one per joint sample)."""

    def __init__(self, capacity: int = HISTORY):
        self.joint = StreamHistory(capacity, 2)
        self.desired = StreamHistory(capacity, 2)
        self.activation_square = StreamHistory(capacity, 1)

    def cost(self, task: Task, cycles: int) -> tuple[float, float, float] | None:
        """(J1, J2, J) over the last ``cycles`` periods of ``task``; None until both streams cover them.

        J2 is the mean of ((theta - theta_d) / A)^2 at the desired samples in the window, theta
        linearly interpolated at their stamps; J1 the mean of a_f^2 + a_e^2 over the joint samples in it.
        """
        joint, desired, square = self.joint.rows, self.desired.rows, self.activation_square.rows[:, 0]
        if len(joint) < 2 or len(desired) < 2 or square.size == 0:
            return None
        end = min(joint[-1, 0], desired[-1, 0])
        start = end - cycles / task.frequency * 1e9
        if joint[0, 0] > start or desired[0, 0] > start:
            return None
        window = desired[np.searchsorted(desired[:, 0], start) : np.searchsorted(desired[:, 0], end, "right")]
        theta = np.interp(window[:, 0], joint[:, 0], joint[:, 1])
        j2 = float(np.mean(((theta - window[:, 1]) / task.amplitude) ** 2))
        if window.shape[0] == 0:
            return None
        samples = joint.shape[0] - int(np.searchsorted(joint[:, 0], start))
        j1 = float(np.mean(square[-samples:]))
        return j1, j2, float(task.cost(j1, j2))


def matched_by_stamp(stamps: np.ndarray, theta: np.ndarray, desired_stamps: np.ndarray,
                     theta_d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(stamps, theta - theta_d) at the stamps both streams carry (ns, rad): tracking on one clock."""
    common, i, j = np.intersect1d(np.asarray(stamps), np.asarray(desired_stamps), assume_unique=False,
                                  return_indices=True)
    return common, np.asarray(theta)[i] - np.asarray(theta_d)[j]
