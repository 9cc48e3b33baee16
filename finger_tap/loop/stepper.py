"""The simulator's stepping, ROS-free: commands held on the schedule's time line, the motion's start, its samples.

A command is the excitation pair of one ``muscle_excitation`` message with the name of
the node that published it and its publication sequence number. The followed
:class:`~finger_tap.loop.playback.Playback` (the generator's announced schedule) says when
each sequence number holds, so the hold follows the sample sequence, not arrival times:
transport latency and executor jitter do not distort the motion, and every state is
stamped on the generator's clock (the one ``desired_joint_states`` carries).

The motion starts at a period boundary of the playing set (at once when the grid begins
there, as it does when the generator starts), from the set's start state: the task's start
on theta_d (theta_d(0), theta_d'(0), a = u(0), static fibres), or the state the set names.
A simulator that joins a running generator, or is reset, therefore starts on the task
rather than at an arbitrary phase. Commands are integrated in batches, each interval in
equal RK4 substeps no longer than the plant's time step, by the compiled
:func:`~finger_tap.model.simulation.integrate_held`.

An external torque about the joint (a disturbance, :meth:`Stepper.apply_torque`) is held from
the first command interval that starts at or after its stamp until the next one takes over
(a stamp already passed: from the next interval integrated); batches are split at those
interval boundaries, so a pulse starts and ends on the command grid whatever the transport
delay. It is an input of the dynamics (:data:`~finger_tap.model.layout.EXTERNAL_TORQUE` of
the stepper's own copy of the packed plant): zero, the model's default path is unchanged.

Commands from any other publisher are rejected and counted (one is followed at a time: the
node that publishes the schedule; a name the graph does not know yet is not held against a
command); a sequence number that skips ahead means commands were
lost: the last command is held over them (counted); one that is not ahead is a duplicate or
late (counted, dropped). Without a schedule (commands typed by hand), :meth:`Stepper.free_run`
follows one publisher from rest.
"""

from __future__ import annotations

import bisect
import math
from collections import Counter, deque
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from finger_tap.loop.playback import Playback
from finger_tap.model import Plant, State, static_start
from finger_tap.model import layout as L
from finger_tap.model.simulation import integrate_held
from finger_tap.optim.task import Task

NS = 1_000_000_000
#: Prefix of a source name for a publisher known only to be in another process than the schedule's (discovery has
#: not named it yet): its commands are foreign from the first one.
OTHER_PROCESS = "?"
#: A new grid whose origin is further ahead of the motion than this is a restart of the time line (a clock reset,
#: another generator), not lost commands: the motion restarts at its next period boundary instead of holding the
#: last command over every interval between (a /clock reset to 1000 s held a million intervals at once), ns.
RESTART_JUMP_NS = 5 * NS
#: Commands waiting behind a refused schedule entry (:meth:`Stepper.refuse`) at most; beyond, the oldest are dropped.
MAX_WAITING = 10_000
#: Before the motion starts, a boundary that falls between samples is accepted within half a sample once
#: this much of the schedule has gone by without one on the sample grid, ns.
START_PATIENCE_NS = 2 * NS


@dataclass(frozen=True)
class Command:
    """One received ``muscle_excitation``: who sent it, its publication sequence number, (u_flexor, u_extensor)."""

    source: str
    sequence: int
    u: tuple[float, float]


@dataclass(frozen=True, eq=False)
class Sample:
    """A state to publish: at ``stamp_ns``, with the command held over the interval that ended there."""

    stamp_ns: int
    state: np.ndarray  #: (6,) in STATE_NAMES order
    command: tuple[float, float]


def hold_steps(plant: Plant, command_period_ns: int) -> tuple[int, float]:
    """(RK4 steps per command interval, their length h in s): equal steps no longer than the plant's time step."""
    substeps = math.ceil(command_period_ns / NS / plant.simulation.time_step - 1e-9)
    return substeps, command_period_ns / NS / substeps


class Stepper:
    """Integrates the finger under the zero-order hold of followed commands (see the module docstring).

    ``command_period_ns`` is the generator's sample period T; a state is published at every
    stamp that is a multiple of ``publish_every`` T (so on the grid of ``desired_joint_states``
    when the generator's desired rate is the publish rate) and at the motion's start.
    """

    def __init__(self, plant: Plant, task: Task, command_period_ns: int, publish_every: int = 1):
        self.plant = plant
        self.task = task
        self.period = int(command_period_ns)
        self.publish_every = int(publish_every)
        self.substeps, self.h = hold_steps(plant, self.period)  #: RK4 steps per command, and their length (s)
        self.playback: Playback | None = None  #: the followed schedule
        self.queue: deque[Command] = deque()
        self.x: np.ndarray | None = None  #: state (6,), None until the motion starts
        self.t_ns = 0  #: physics time: the stamp at which the next interval starts
        self.u = (0.0, 0.0)  #: the held command
        self.next_sequence: int | None = None  #: the sequence number expected next, once started
        self.seen_ns = 0  #: the schedule time up to which commands have been used (integrated or passed over)
        self.counts: Counter[str] = Counter()  #: intervals, held, lost, late, foreign, before_start, ...
        self.events: list[str] = []  #: log lines for the node (drained by :meth:`take_events`)
        self._waiting_since: int | None = None  #: schedule time the wait for a start boundary began
        self._foreign: set[str] = set()
        self._refused_from: int | None = None  #: commands from this sequence number on belong to a refused entry
        self.packed = plant.packed.copy()  #: the packed plant with the held external torque (writable copy)
        self._torques: list[tuple[int, int, float]] = []  #: pending (from ns, arrival number, N m), in stamp order
        self._arrivals = 0

    @property
    def torque(self) -> float:
        """The external torque held now, N m (flexion positive)."""
        return float(self.packed[L.EXTERNAL_TORQUE])

    # -- inputs ---------------------------------------------------------------------------------

    def follow(self, playback: Playback) -> None:
        """A schedule entry: a set switch on the followed grid, or a new grid (or generator) to follow."""
        previous = self.playback
        self.playback = playback
        if self._refused_from is not None:  # the commands of the refused entry, before this one's, are dropped
            kept = deque(c for c in self.queue if not self._refused_from <= c.sequence < playback.first_sequence)
            self.counts["off_clock"] += len(self.queue) - len(kept)
            self.queue = kept
            self._refused_from = None
        if previous is not None and previous.same_grid(playback):
            return
        if previous is not None and previous.source != playback.source:
            self.events.append(f"following '{playback.source}' (was '{previous.source}')")
        if self.x is not None:
            jump = playback.grid_origin_ns - self.t_ns
            if jump < 0 and playback.stamp(playback.first_sequence) < self.t_ns - NS:
                self.events.append(f"the generator's time line restarted {-jump * 1e-9:.3f} s behind the motion "
                                   "(its clock went backwards?): its commands are late until they pass "
                                   f"t = {self.t_ns * 1e-9:.6f} s")
            elif jump > RESTART_JUMP_NS:
                self.events.append(f"the generator's time line restarted {jump * 1e-9:.3f} s ahead of the motion "
                                   "(its clock was reset?): the motion restarts at its next period boundary")
                self.x = None
                self._waiting_since = None
            self.next_sequence = playback.first_sequence

    def refuse(self, playback: Playback) -> None:
        """A schedule entry not on this node's time line (another /clock publisher's): not followed. Commands from
        its first sequence number on wait (at most :data:`MAX_WAITING`) for the next entry followed, which may come
        after its own first commands: those before it are then dropped, counted as ``off_clock``."""
        first = playback.first_sequence  # after another refused entry, the earlier one's commands wait too
        self._refused_from = first if self._refused_from is None else min(self._refused_from, first)
        self.counts["refused_schedules"] += 1

    def free_run(self, source: str, first_sequence: int, stamp_ns: int) -> None:
        """Follow ``source`` without a schedule: sequence ``first_sequence`` holds from about ``stamp_ns`` (rounded
        down to the sample grid), from rest."""
        stamp_ns -= stamp_ns % self.period
        self.playback = Playback(None, stamp_ns, stamp_ns, self.period, first_sequence, None, source)
        self.events.append(f"no excitation_schedule: following '{source}' from rest at t = {stamp_ns * 1e-9:.6f} s")

    def receive(self, commands: Iterable[Command]) -> None:
        """Queue received commands, in arrival order."""
        self.queue.extend(commands)

    def apply_torque(self, torque: float, stamp_ns: int) -> None:
        """Hold ``torque`` (N m about the MCP joint, flexion positive) from the first command interval starting at or
        after ``stamp_ns`` (ns, the schedule's clock; 0: at once) until the next torque takes over. Two torques
        stamped alike: the later received wins. The caller checks the value (finite, within the contract's range)."""
        if not math.isfinite(torque):
            raise ValueError(f"external torque must be finite, got {torque!r}")
        self._arrivals += 1
        bisect.insort(self._torques, (int(stamp_ns), self._arrivals, float(torque)))
        self.counts["torques"] += 1

    def reset(self) -> None:
        """Back to the set's start at its next period boundary (time keeps going forward)."""
        if self.x is not None:
            self.x = None
            self._waiting_since = None
            self.events.append(f"reset at t = {self.t_ns * 1e-9:.6f} s: the motion restarts at the next period "
                               "boundary")

    # -- stepping ---------------------------------------------------------------------------------

    @property
    def started(self) -> bool:
        """Whether the motion is running."""
        return self.x is not None

    @property
    def state(self) -> State | None:
        """The current state, None before the start."""
        return None if self.x is None else State(self.x)

    def step(self, clock_ns: int | None = None) -> list[Sample]:
        """Use the queued commands whose interval starts at or before ``clock_ns`` (None: all, lockstep)."""
        samples: list[Sample] = []
        run: list[tuple[float, float]] = []  # consecutive intervals to integrate from self.t_ns
        while self.queue:
            c = self.queue[0]
            p = self.playback
            if p is None:
                break  # wait for the schedule: it says when each command holds
            if c.source and c.source != p.source and (p.source or c.source.startswith(OTHER_PROCESS)):
                # '' is a name discovery has not brought yet (the schedule's process)
                self.queue.popleft()
                self._reject_foreign(c.source)
                continue
            if c.sequence < p.first_sequence:
                self.queue.popleft()
                self.counts["before_schedule"] += 1
                continue
            if self._refused_from is not None and c.sequence >= self._refused_from:
                if len(self.queue) <= MAX_WAITING:
                    break  # whose they are, the next entry followed says
                self.queue.popleft()
                self.counts["off_clock"] += 1
                continue
            stamp = p.stamp(c.sequence)
            if clock_ns is not None and stamp > clock_ns:
                break  # paced: not due yet
            self.queue.popleft()
            self.seen_ns = max(self.seen_ns, stamp + self.period)
            if self.x is None:
                if not self._is_start(p, stamp):
                    self.counts["before_start"] += 1
                    continue
                samples.append(self._start(p, stamp, c.u))
            expected = self.t_ns + len(run) * self.period
            if stamp < expected or (self.next_sequence is not None and c.sequence < self.next_sequence):
                self.counts["late"] += 1
                continue
            lost = (stamp - expected) // self.period
            if lost:
                self.counts["lost"] += lost
                run.extend([run[-1] if run else self.u] * lost)
            run.append(c.u)
            self.next_sequence = c.sequence + 1
        samples += self._integrate(run)
        return samples

    def hold_until(self, clock_ns: int) -> list[Sample]:
        """Hold the last command over every interval ending at or before ``clock_ns`` (no command came)."""
        if self.x is None:
            return []
        n = max(0, (clock_ns - self.t_ns) // self.period)
        self.counts["held"] += n
        samples = self._integrate([self.u] * n)
        self.seen_ns = max(self.seen_ns, self.t_ns)
        return samples

    def take_events(self) -> list[str]:
        """The log lines since the last call."""
        events, self.events = self.events, []
        return events

    # -- internals --------------------------------------------------------------------------------

    def _reject_foreign(self, source: str) -> None:
        self.counts["foreign"] += 1
        if source not in self._foreign:
            self._foreign.add(source)
            self.events.append(f"rejecting muscle_excitation from '{source}': following '{self.playback.source}', "
                               "the node that publishes excitation_schedule")

    def _is_start(self, p: Playback, stamp: int) -> bool:
        """Whether the motion may start with the sample at ``stamp`` (on a period boundary of the set)."""
        if p.excitation is None or p.on_boundary(stamp):
            return True
        if self._waiting_since is None:
            self._waiting_since = stamp
        return stamp - self._waiting_since >= START_PATIENCE_NS and p.on_boundary(stamp, self.period / 2)

    def _start(self, p: Playback, stamp: int, u: tuple[float, float]) -> Sample:
        """Begin the motion at ``stamp`` from the set's start state (from rest without a set)."""
        if p.excitation is None:
            start = static_start(self.plant, 0.0, 0.0, u)
        else:
            start = p.start_state(self.task, self.plant)
        self.x = start.array.copy()
        self.t_ns = stamp
        self.u = u
        self._waiting_since = None
        offset = 0.0 if p.excitation is None else p.boundary_offset(stamp) * 1e-6
        self.events.append(f"motion starts at t = {stamp * 1e-9:.6f} s"
                           + (f" ({offset:+.3f} ms from a period boundary)" if abs(offset) > 1e-3 else ""))
        return Sample(stamp, self.x.copy(), self.u)

    def _integrate(self, commands: list[tuple[float, float]]) -> list[Sample]:
        """Integrate one interval per command from ``t_ns``, the external torque changing where it is due; the
        samples due on the publish grid."""
        samples: list[Sample] = []
        done = 0
        while done < len(commands):
            while self._torques and self._torques[0][0] <= self.t_ns:  # due at (or before) this interval
                self.packed[L.EXTERNAL_TORQUE] = self._torques.pop(0)[2]
            n = len(commands) - done
            if self._torques:  # up to the first interval that starts at or after the next change
                n = min(n, max(1, -(-(self._torques[0][0] - self.t_ns) // self.period)))
            samples += self._integrate_run(commands[done:done + n])
            done += n
        return samples

    def _integrate_run(self, commands: list[tuple[float, float]]) -> list[Sample]:
        """Integrate one interval per command from ``t_ns`` under the torque held now."""
        states = integrate_held(self.packed, self.x, np.array(commands), self.substeps, self.h)
        first = self.t_ns + self.period  # a multiple of the period: grids start on it
        samples = [Sample(first + i * self.period, states[i], commands[i])
                   for i in range((-first // self.period) % self.publish_every, len(commands), self.publish_every)]
        self.x, self.u = states[-1].copy(), commands[-1]
        self.t_ns += len(commands) * self.period
        self.counts["intervals"] += len(commands)
        return samples
