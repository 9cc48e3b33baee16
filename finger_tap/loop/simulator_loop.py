"""The simulator node's logic, ROS-free: pacing against the wall clock, the lockstep /clock, start-up and stalls.

Around a :class:`~finger_tap.loop.stepper.Stepper`:

- **Paced** (``real_time_factor`` r > 0): with ``publish_clock``, simulation time (``/clock``)
  waits at one sample period until commands come (a sim-time generator starts on the first
  ``/clock`` it sees), then runs at r times the wall clock (re-anchored, not sprinting, after
  a stall of more than :data:`MAX_LAG_NS`); without it, simulation time is the node's own
  clock, which the generator shares (both on the wall clock, or both on an outside ``/clock``).
  Each tick integrates the commands due up to that time; the last command is held only when
  the commands have been due for :data:`STALE_NS` of wall time and none came (the generator is
  gone). The wait counts from the first tick that found a command missing, not from the last
  command: after a stall of this node (a descheduled process, a page fault), /clock jumps
  ahead and a sim-time generator can only send the commands for it once it sees it.
- **Lockstep** (r = 0, needs ``publish_clock``): physics advances only by the commands it
  receives, and ``/clock`` moves on by a window whenever fewer than half a window of commands
  is left, so the generator sends the next window while the last one is integrated.

Before the first command ``/clock`` is published only once the node says the generator
(and any required listener) is matched; if the generator announced a schedule but its first
samples were lost anyway, time moves on by one period after :data:`FIRST_COMMAND_RETRY_NS`
so it sends more (a generator with nothing to play yet, waiting for the optimizer's first
solve, is not warned about).

With ``publish_clock`` this node's /clock is the only time line: a schedule entry whose grid
starts more than :data:`OFF_CLOCK_NS` ahead of it (a generator that took another node's /clock,
1000 s, for its own) is refused with its commands, and warned about, instead of moving the
motion onto that time line (which left the physics waiting for commands 950 s ahead of /clock);
the generator comes back to this clock by itself once the other publisher stops (its clock then
runs behind its last sample: :mod:`finger_tap.loop.playback`).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

from finger_tap.loop.playback import Playback
from finger_tap.loop.stepper import Command, Sample, Stepper

NS = 1_000_000_000
#: Paced: with the next command due but missing for this long (wall), the last one is held and time goes on, ns
#: (0.5 s held 13-795 intervals on 2 cores during a cold start or a flood: a starved generator, not a gone one).
STALE_NS = 2 * NS
#: Paced: simulation time re-anchors to the wall clock when it falls this far behind, ns.
MAX_LAG_NS = NS
#: Before the first command: with the generator matched but no command for this long (wall), /clock moves on
#: by one period so a sim-time generator wakes again, ns.
FIRST_COMMAND_RETRY_NS = 5 * NS
#: Lockstep: with no command for this long (wall) after the motion started, warn (the loop is stuck), ns.
STALL_NS = 5 * NS
#: With ``publish_clock``: a schedule whose grid starts further ahead of this node's /clock than this is not on
#: this clock (the generator followed another /clock publisher, or is not on sim time): refused, ns.
OFF_CLOCK_NS = NS


@dataclass
class Output:
    """What the node publishes after a call: states, the /clock value (None: none), and log lines."""

    samples: list[Sample] = field(default_factory=list)
    clock_ns: int | None = None
    info: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


class SimulatorLoop:
    """Pacing, lockstep and start-up around a stepper; every time argument is an integer ns."""

    def __init__(self, stepper: Stepper, *, real_time_factor: float, publish_clock: bool, window_ns: int):
        if real_time_factor == 0.0 and not publish_clock:
            raise ValueError("lockstep (real_time_factor 0) needs publish_clock")
        self.stepper = stepper
        self.rtf = float(real_time_factor)
        self.publish_clock = publish_clock
        self.window_ns = int(window_ns)
        self.clock_ns = stepper.period  #: simulation time, while this node owns it (publish_clock)
        self._anchor: tuple[int, int] | None = None  #: (simulation, wall) time the paced clock runs from
        self._last_command: int | None = None  #: wall time of the last followed command
        self._ready_at: int | None = None  #: wall time the generator was first matched
        self._missing_since: int | None = None  #: wall time a tick first found a due command missing

    @property
    def lockstep(self) -> bool:
        return self.rtf == 0.0

    def on_schedule(self, playback: Playback) -> Output:
        """A schedule entry arrived: followed, or refused if it is not on this node's /clock."""
        if self.publish_clock and playback.grid_origin_ns > self.clock_ns + OFF_CLOCK_NS:
            self.stepper.refuse(playback)
            out = self._output([])
            out.warnings.append(f"excitation_schedule from '{playback.source}' starts its time line at "
                                f"{playback.grid_origin_ns * 1e-9:.6f} s, ahead of this node's /clock "
                                f"({self.clock_ns * 1e-9:.6f} s): not on this clock (another /clock publisher, or a "
                                "generator not on use_sim_time); refused with its commands")
            return out
        self.stepper.follow(playback)
        # lockstep: commands that came before their entry waited for it; used now, or nothing would move /clock on
        return self._lockstep_step() if self.lockstep and self.stepper.queue else self._output([])

    def on_commands(self, commands: Iterable[Command], wall_ns: int) -> Output:
        """Commands arrived (lockstep integrates them now; paced, the next tick does)."""
        commands = list(commands)
        if not commands:
            return Output()
        self.stepper.receive(commands)
        self._last_command = wall_ns
        return self._lockstep_step() if self.lockstep else Output()

    def _lockstep_step(self) -> Output:
        """Integrate every queued command; move /clock on by a window when less than half a window is left."""
        out = self._output(self.stepper.step())
        if self.stepper.seen_ns > self.clock_ns - self.window_ns // 2:
            self.clock_ns += self.window_ns
            out.clock_ns = self.clock_ns
        return out

    def on_tick(self, wall_ns: int, node_clock_ns: int) -> Output:
        """Paced: move simulation time on, integrate what is due, hold if the commands stopped."""
        if self.lockstep:
            return Output()
        if not self.publish_clock:
            now = node_clock_ns
        elif self._last_command is None:
            now = self.clock_ns  # frozen until commands come
        else:
            now = self._paced(wall_ns)
        physics_ns = self.stepper.t_ns
        samples = self.stepper.step(now)
        if self.stepper.t_ns != physics_ns:
            self._missing_since = None  # commands came and were used
        if self.stepper.started and self.stepper.t_ns + self.stepper.period <= now:  # an interval due, no command
            if self._missing_since is None:
                self._missing_since = wall_ns
            elif wall_ns - self._missing_since > STALE_NS:
                samples += self.stepper.hold_until(now)
        out = self._output(samples)
        out.clock_ns = self.clock_ns if self.publish_clock else None
        return out

    def on_idle(self, wall_ns: int, ready: bool) -> Output:
        """Slow housekeeping: /clock before the first command (once ``ready``: the generator matched), retries,
        and the lockstep stall warning."""
        out = Output()
        if not self.publish_clock:
            return out
        if self._last_command is None:
            if not ready:
                return out
            if self._ready_at is None or self.stepper.playback is None:  # nothing announced: nothing is lost yet
                self._ready_at = wall_ns
            elif wall_ns - self._ready_at > FIRST_COMMAND_RETRY_NS:
                out.warnings.append("no command since the generator matched: moving /clock on by one period")
                self.clock_ns += self.stepper.period
                self._ready_at = wall_ns
            out.clock_ns = self.clock_ns
        elif self.lockstep and wall_ns - self._last_command > STALL_NS:
            out.warnings.append(
                f"lockstep: no command for {(wall_ns - self._last_command) * 1e-9:.0f} s; physics at "
                f"t = {self.stepper.t_ns * 1e-9:.6f} s waits for the commands up to /clock "
                f"{self.clock_ns * 1e-9:.6f} s")
        elif self.lockstep:
            out.clock_ns = self.clock_ns  # resend: a lost /clock would stall a sim-time generator
        return out

    def _paced(self, wall_ns: int) -> int:
        """Simulation time at ``wall_ns``: r times the wall clock since the anchor; re-anchored after a stall."""
        if self._anchor is None:
            self._anchor = (self.clock_ns, wall_ns)
        anchor_sim, anchor_wall = self._anchor
        target = anchor_sim + round((wall_ns - anchor_wall) * self.rtf)
        if target - self.clock_ns > MAX_LAG_NS:  # far behind (the machine stalled): do not sprint
            self._anchor = (self.clock_ns, wall_ns)
            target = self.clock_ns
        self.clock_ns = max(self.clock_ns, target)
        return self.clock_ns

    def _output(self, samples: list[Sample]) -> Output:
        return Output(samples=samples, info=self.stepper.take_events())
