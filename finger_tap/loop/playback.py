"""The excitation generator's logic, ROS-free: the sample grid, period-boundary switches, the schedule it announces.

Samples lie on the grid t_k = k T of the generator's clock (T = 1 / rate, in integer
ns); sample k holds over [t_k, t_k + T) and its value is the series at the middle of that
interval, so the simulator's zero-order hold has no half-sample lag. Each call of
:meth:`Player.due` publishes every sample due since the last one (a batch after a late
wake-up, or a lockstep ``/clock`` jump of a whole window; never a gap). A grid restarts at
"now" on the first sample, after a stall longer than :data:`MAX_CATCH_UP`, or after the clock
was reset; a clock that goes backwards only for a while is waited out (stamps never run back).

A new coefficient set takes effect at the next period boundary of the running one (a
sample belongs to the new set when the middle of its hold interval is past the boundary);
its phase 0 is that boundary. A set made for one boundary (a closed-loop re-plan, from the
state predicted there) takes effect at that boundary or not at all: if the boundary's first
sample went out already, or the boundary is not one of the running set's, it is dropped and
counted (:attr:`Player.dropped`), never played a period late from a state it was not made for.
Every start of a grid or of a set is announced as a
:class:`Playback` (the ``excitation_schedule`` topic): which publication sequence number
holds from which stamp, and where the set's phase 0 is. That is what lets the simulator
stamp its states on the generator's clock and start the motion at a defined phase.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field, replace

import numpy as np

from finger_tap.model import Excitation, State
from finger_tap.optim.task import Task

NS = 1_000_000_000
#: Largest catch-up batch, s of samples; a longer stall, or time going backwards, restarts the grid at "now".
MAX_CATCH_UP = 1.0
#: The node clock behind the last published sample for this long (steady clock) is a reset, not a fault, ns.
CLOCK_RESET_NS = 2 * NS
#: A stamp within this of a period boundary is on it, ns (boundaries are rounded to whole ns).
ON_BOUNDARY_NS = 1000


@dataclass(frozen=True, eq=False)
class Playback:
    """One entry of the schedule: a coefficient set, its phase 0, and the generator's sample grid.

    The command with publication sequence number ``first_sequence + k`` holds from
    ``grid_origin_ns + k * sample_period_ns``. ``start`` is the state at phase 0 if the
    set names one (a periodic optimum), else None: the task's start on theta_d.
    ``excitation`` None is a grid without a set (commands typed by hand, followed from rest).
    """

    excitation: Excitation | None  #: frequency and amplitude set
    set_origin_ns: int  #: phase 0 of the set, ns on the generator's clock
    grid_origin_ns: int  #: stamp of the grid's first sample, ns
    sample_period_ns: int  #: T, ns
    first_sequence: int  #: publication sequence number of the grid's first sample (1-based)
    start: State | None = field(default=None)
    source: str = ""  #: the publishing node, when known (filled in by the receiver)

    @property
    def period_ns(self) -> float:
        """The set's period, ns (not rounded)."""
        return NS / self.excitation.frequency

    def stamp(self, sequence: int) -> int:
        """When the command with publication sequence number ``sequence`` starts to hold, ns."""
        return self.grid_origin_ns + (sequence - self.first_sequence) * self.sample_period_ns

    def same_grid(self, other: Playback) -> bool:
        """Whether ``other`` continues this grid (a set switch), rather than starting a new one; an unknown
        source ('') matches any."""
        return (self.grid_origin_ns, self.sample_period_ns, self.first_sequence) == (
            other.grid_origin_ns, other.sample_period_ns, other.first_sequence) and (
            not self.source or not other.source or self.source == other.source)

    def boundary_offset(self, stamp_ns: int) -> float:
        """Signed distance of ``stamp_ns`` to the nearest period boundary of the set, ns."""
        cycles = (stamp_ns - self.set_origin_ns) / self.period_ns
        return (cycles - round(cycles)) * self.period_ns

    def first_sample(self, boundary_ns: int) -> int:
        """The stamp of the grid's first sample whose hold interval's middle is at or past ``boundary_ns``: the
        first sample of a set that takes over there, ns."""
        T = self.sample_period_ns
        return self.grid_origin_ns - ((self.grid_origin_ns + T // 2 - boundary_ns) // T) * T  # ceil, in integers

    def on_boundary(self, stamp_ns: int, tolerance_ns: float = ON_BOUNDARY_NS) -> bool:
        """Whether a sample starting at ``stamp_ns`` starts a period of the set (its phase is 0)."""
        return stamp_ns >= self.set_origin_ns and abs(self.boundary_offset(stamp_ns)) <= tolerance_ns

    def start_state(self, task: Task, plant) -> State:
        """The state the motion starts from at a period boundary of this set."""
        return self.start if self.start is not None else task.matching(self.excitation).start_state(
            plant, self.excitation)


@dataclass(frozen=True, eq=False)
class Batch:
    """Samples to publish: muscle_excitation for every stamp, desired_joint_states where ``desired``."""

    stamps: np.ndarray  #: (n,) int64 ns
    excitation: np.ndarray  #: (n, 2) u of flexor, extensor
    desired: np.ndarray  #: (m,) indices into stamps of the samples on the desired grid
    theta_d: np.ndarray  #: (m,) rad
    omega_d: np.ndarray  #: (m,) rad/s
    announcements: tuple[Playback, ...]  #: schedule entries that begin in this batch, in order (publish first)


class Player:
    """Plays coefficient sets on a sample grid: what to publish at each wake-up (see the module docstring).

    ``task`` gives the amplitude of sets that name none (and the start on theta_d);
    ``desired_every`` is the spacing of desired_joint_states in samples (1 = every sample).
    """

    def __init__(self, task: Task, sample_period_ns: int, desired_every: int = 1):
        if sample_period_ns <= 0 or desired_every < 1:
            raise ValueError("sample_period_ns must be > 0 and desired_every >= 1")
        self.task = task
        self.period = int(sample_period_ns)
        self.desired_every = int(desired_every)
        self.active: Playback | None = None
        self.pending: tuple[Excitation, State | None, int | None] | None = None  #: set, start, boundary (ns)
        self.next_index: int | None = None  #: next sample k (at k T) to publish
        self.published = 0  #: muscle_excitation messages published so far (the next one is number published + 1)
        self.events: list[str] = []  #: log lines for the node (it drains them)
        self.dropped: Counter[str] = Counter()  #: sets made for a boundary, not played: "late", "off_boundary"
        self._behind_since: int | None = None

    def play(self, excitation: Excitation, start: State | None = None, boundary_ns: int | None = None) -> bool:
        """Queue a set: it starts at the next period boundary of the running one, or with the first sample.

        With ``boundary_ns`` (ns on this clock) it starts at that period boundary of the running
        set, or is dropped (False; counted in :attr:`dropped`, a line in :attr:`events`): "late"
        when the boundary's first sample was published already, "off_boundary" when no set is
        running or the boundary is not one of its. A newer set replaces one still pending.
        """
        if excitation.amplitude is None:
            excitation = replace(excitation, amplitude=self.task.amplitude)
        if boundary_ns is not None:
            reason = self._unplayable(int(boundary_ns))
            if reason is not None:
                self.dropped[reason] += 1
                self.events.append(f"set made for the boundary at {boundary_ns * 1e-9:.6f} s dropped: "
                                   + ("its first sample went out already" if reason == "late" else
                                      "not a period boundary of the set playing"))
                return False
        self.pending = (excitation, start, None if boundary_ns is None else int(boundary_ns))
        return True

    def _unplayable(self, boundary_ns: int) -> str | None:
        """Why a set made for ``boundary_ns`` cannot start there ("late", "off_boundary"), or None."""
        if self.active is None or self.next_index is None or not self.active.on_boundary(boundary_ns):
            return "off_boundary"
        if self.active.first_sample(boundary_ns) < self.next_index * self.period:
            return "late"
        return None

    def due(self, now_ns: int, wall_ns: int = 0) -> Batch | None:
        """Every sample with t_k <= ``now_ns`` not yet published (None: nothing to publish).

        ``wall_ns`` (a steady clock) times how long the node clock has been behind the last
        sample published: behind for less than :data:`CLOCK_RESET_NS` it is a fault (another
        ``/clock`` publisher) and nothing is published until time passes that sample again, so
        stamps never run backwards; behind for longer, the clock was reset (its source
        restarted) and a new grid starts there.
        """
        if (self.active is None and self.pending is None) or now_ns <= 0:
            return None
        due = now_ns // self.period  # last k with t_k <= now
        announcements: list[Playback] = []
        if self.next_index is not None and due < self.next_index - 1:  # time went backwards
            if self._behind_since is None:
                self._behind_since = wall_ns
                self.events.append(f"time went backwards from {(self.next_index - 1) * self.period * 1e-9:.6f} s to "
                                   f"{now_ns * 1e-9:.6f} s (another /clock publisher?): waiting for it to pass the "
                                   "last sample")
            if wall_ns - self._behind_since < CLOCK_RESET_NS:
                return None
            self.events.append(f"the clock stayed behind for {CLOCK_RESET_NS * 1e-9:g} s: it was reset; a new grid "
                               f"starts at {now_ns * 1e-9:.6f} s")
            self.next_index = None
        self._behind_since = None
        if self.next_index is None or due - self.next_index + 1 > MAX_CATCH_UP * NS / self.period:
            announcements.append(self._new_grid(due))  # the first sample, or a stall too long to catch up
        if due < self.next_index:
            return None
        stamps = np.arange(self.next_index, due + 1, dtype=np.int64) * self.period
        self.next_index = due + 1
        sets = self._split(stamps, announcements)
        u = np.concatenate([self._excitation(p, s) for p, s in sets])
        desired = np.flatnonzero(stamps // self.period % self.desired_every == 0)
        theta_d, omega_d = self._desired(sets, stamps, desired)
        self.published += stamps.size
        return Batch(stamps, u, desired, theta_d, omega_d, tuple(announcements))

    def _new_grid(self, index: int) -> Playback:
        """Restart the grid at sample ``index``: the pending set (else the active one) starts there at phase 0."""
        if self.pending is not None and self.pending[2] is not None:  # made for a boundary of the grid left behind
            self.dropped["late"] += 1
            self.events.append(f"set made for the boundary at {self.pending[2] * 1e-9:.6f} s dropped: the grid "
                               "restarted before it")
            self.pending = None
        excitation, start, _ = self.pending if self.pending is not None else (
            self.active.excitation, self.active.start, None)
        self.pending = None
        origin = index * self.period
        self.next_index = index
        self.active = Playback(excitation, origin, origin, self.period, self.published + 1, start)
        return self.active

    def _split(self, stamps: np.ndarray, announcements: list[Playback]) -> list[tuple[Playback, np.ndarray]]:
        """The batch's stamps per set: a pending set takes over from the first sample past the next boundary."""
        if self.pending is None:
            return [(self.active, stamps)]
        active = self.active
        excitation, start, boundary = self.pending
        if boundary is None:  # the next boundary
            cycles = math.ceil((stamps[0] - active.set_origin_ns) / active.period_ns - 1e-9)
            boundary = active.set_origin_ns + round(cycles * active.period_ns)
        split = int(np.searchsorted(stamps, active.first_sample(boundary)))
        if split == stamps.size:
            return [(active, stamps)]
        self.pending = None
        self.active = replace(active, excitation=excitation, start=start, set_origin_ns=boundary)
        announcements.append(self.active)
        return [(active, stamps[:split]), (self.active, stamps[split:])]

    def _excitation(self, playback: Playback, stamps: np.ndarray) -> np.ndarray:
        """u of each sample: the set at the middle of its hold interval, clipped to [0, 1]."""
        if stamps.size == 0:
            return np.empty((0, 2))
        phase = (stamps - playback.set_origin_ns + self.period / 2) * 1e-9
        return np.clip(playback.excitation.evaluate(phase), 0.0, 1.0)

    def _desired(self, sets: list[tuple[Playback, np.ndarray]], stamps: np.ndarray,
                 desired: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """theta_d and its rate at the desired samples, each from the set that holds there."""
        theta = np.empty(desired.size)
        omega = np.empty(desired.size)
        begin = 0
        for playback, part in sets:
            end = begin + part.size
            mine = (desired >= begin) & (desired < end)
            task = self.task.matching(playback.excitation)
            phase = (stamps[desired[mine]] - playback.set_origin_ns) * 1e-9
            theta[mine], omega[mine] = task.desired_angle(phase), task.desired_velocity(phase)
            begin = end
        return theta, omega
