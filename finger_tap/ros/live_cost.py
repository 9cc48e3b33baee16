"""The optimizer's live cost: J1, J2 and J over the last cycles of the streamed motion (MODEL.md section 6).

ROS-free: the optimizer node feeds it the samples it takes from ``joint_states``,
``desired_joint_states`` and ``muscle_states``. Histories are fixed-size numpy buffers,
so a cost over the last few cycles reads a contiguous slice instead of converting a
minute of samples each time (which, at 1 kHz, cost more than the messages themselves).
"""

from __future__ import annotations

import numpy as np

from finger_tap.model.parameters import Parameters
from finger_tap.model.simulation import total_cost

#: Samples kept per stream (60 s at 1 kHz).
HISTORY = 60_000


class StreamHistory:
    """The last ``capacity`` rows of a stream of fixed-width float rows, readable as one array."""

    def __init__(self, capacity: int, width: int):
        self._buffer = np.empty((2 * capacity, width))
        self._capacity = capacity
        self._end = 0

    def append(self, *row: float) -> None:
        """Add one row (``width`` numbers); the oldest is forgotten once ``capacity`` are kept."""
        if self._end == self._buffer.shape[0]:  # full: keep the newest half, at the front (amortized O(1))
            self._buffer[: self._capacity] = self._buffer[self._end - self._capacity : self._end]
            self._end = self._capacity
        self._buffer[self._end] = row
        self._end += 1

    @property
    def rows(self) -> np.ndarray:
        """The kept rows, oldest first (a view: copy it to keep it)."""
        return self._buffer[max(0, self._end - self._capacity) : self._end]

    def __len__(self) -> int:
        return min(self._end, self._capacity)


class LiveCost:
    """Streams of (stamp ns, theta rad), (stamp ns, theta_d rad) and effort a_f^2 + a_e^2 (one per joint sample)."""

    def __init__(self, capacity: int = HISTORY):
        self.joint = StreamHistory(capacity, 2)
        self.desired = StreamHistory(capacity, 2)
        self.effort = StreamHistory(capacity, 1)

    def cost(self, params: Parameters, cycles: int) -> tuple[float, float, float] | None:
        """(J1, J2, J) over the last ``cycles`` periods of ``params.task``; None until both streams cover them.

        J2 is the mean of ((theta - theta_d) / A)^2 at the desired samples in the window, theta
        linearly interpolated at their stamps; J1 the mean effort of the joint samples in it.
        """
        joint, desired, effort = self.joint.rows, self.desired.rows, self.effort.rows[:, 0]
        if len(joint) < 2 or len(desired) < 2 or effort.size == 0:
            return None
        task = params.task
        end = min(joint[-1, 0], desired[-1, 0])
        start = end - cycles / task.frequency * 1e9
        if joint[0, 0] > start or desired[0, 0] > start:
            return None
        window = desired[np.searchsorted(desired[:, 0], start) : np.searchsorted(desired[:, 0], end, "right")]
        theta = np.interp(window[:, 0], joint[:, 0], joint[:, 1])
        j2 = float(np.mean(((theta - window[:, 1]) / task.amplitude) ** 2))
        samples = joint.shape[0] - int(np.searchsorted(joint[:, 0], start))
        j1 = float(np.mean(effort[-samples:]))
        return j1, j2, total_cost(params, j1, j2)
