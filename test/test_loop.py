"""The live loop's logic without ROS: the generator's playback, the simulator's stepping, start-up and pacing.

The generator and the simulator are driven here exactly as their nodes drive them (a batch per
wake-up, commands numbered as the middleware numbers them), and what they produce is checked
against the offline simulation of the same set from the same start.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from finger_tap.loop.playback import CLOCK_RESET_NS, NS, Player
from finger_tap.loop.simulator_loop import FIRST_COMMAND_RETRY_NS, STALE_NS, SimulatorLoop
from finger_tap.loop.stepper import OTHER_PROCESS, Command, Stepper
from finger_tap.model import default_plant, load_coefficients
from finger_tap.optim import default_task

ROOT = Path(__file__).resolve().parents[1]
PLANT = default_plant()
TASK = default_task()
SIX = load_coefficients(ROOT / "config" / "coefficients_6hz.yaml")
TWO = load_coefficients(ROOT / "config" / "example_coefficients.yaml")
MS = 1_000_000
GENERATOR = "/excitation_generator"


def played(player: Player, until_ns: int, step_ns: int = 10 * MS, start_ns: int = 0):
    """Run the player's wake-ups every ``step_ns`` up to ``until_ns``: (schedule entries, commands)."""
    entries, commands = [], []
    for now in range(start_ns + step_ns, until_ns + 1, step_ns):
        batch = player.due(now)
        if batch is None:
            continue
        first = player.published - batch.stamps.size + 1
        entries += [(len(commands), e) for e in batch.announcements]
        commands += [Command(GENERATOR, first + k, (float(u[0]), float(u[1]))) for k, u in enumerate(batch.excitation)]
    return [(k, _named(e)) for k, e in entries], commands


def _named(entry):
    from dataclasses import replace

    return replace(entry, source=GENERATOR)


def run_stepper(entries, commands, publish_every=1, join_at=0):
    """A stepper fed as the node feeds it, from command number ``join_at`` on (0: it ran before the generator):
    the latched schedule entry in force then, later entries as they come, one command per wake-up."""
    stepper = Stepper(PLANT, TASK, MS, publish_every)
    for k, e in entries:
        if k <= join_at:
            stepper.follow(e)
    samples = []
    for i, c in enumerate(commands[join_at:], start=join_at):
        for k, e in entries:
            if k == i and k > join_at:
                stepper.follow(e)
        stepper.receive([c])
        samples += stepper.step()
    return stepper, samples


def offline_theta(excitation, stamps_s):
    task = TASK.matching(excitation)
    run = task.simulate(PLANT, excitation, t_end=float(stamps_s[-1]) + 1e-3)
    return np.interp(stamps_s, run.t, run.theta)


def test_the_first_grid_is_announced_and_samples_hold_the_series_at_their_middle():
    player = Player(TASK, MS, desired_every=10)
    player.play(SIX)
    batch = player.due(7 * MS + 300)
    (entry,) = batch.announcements
    assert (entry.grid_origin_ns, entry.set_origin_ns, entry.first_sequence) == (7 * MS, 7 * MS, 1)
    assert batch.stamps.tolist() == [7 * MS]
    batch = player.due(30 * MS)
    assert batch.announcements == () and batch.stamps[0] == 8 * MS and player.published == 24
    np.testing.assert_allclose(batch.excitation, SIX.evaluate((batch.stamps - 7 * MS + MS / 2) * 1e-9), atol=1e-15)
    assert (batch.stamps[batch.desired] % (10 * MS) == 0).all()  # desired on the grid of its own rate
    phase = (batch.stamps[batch.desired] - 7 * MS) * 1e-9
    np.testing.assert_allclose(batch.theta_d, 0.31 * np.sin(2 * math.pi * 6 * phase), atol=1e-15)


def test_a_stall_restarts_the_grid_and_time_going_back_is_waited_out_unless_it_was_reset():
    player = Player(TASK, MS)
    player.play(SIX)
    player.due(10 * MS)
    batch = player.due(10 * MS + 2 * NS)  # more than MAX_CATCH_UP
    (entry,) = batch.announcements
    assert entry.grid_origin_ns == 10 * MS + 2 * NS and entry.first_sequence == 2 and batch.stamps.size == 1
    last = batch.stamps[-1]
    assert player.due(5 * MS, wall_ns=0) is None  # another /clock publisher, back in time: nothing published
    assert player.due(last + 5 * MS, wall_ns=NS).stamps[0] == last + MS  # the right time again: no gap, no restart
    assert "went backwards" in player.events[0]
    assert player.due(7 * MS, wall_ns=10 * NS) is None
    (entry,) = player.due(8 * MS, wall_ns=10 * NS + CLOCK_RESET_NS).announcements  # behind for 2 s: a reset
    assert entry.grid_origin_ns == 8 * MS and "reset" in player.events[-1]


def test_a_time_line_far_ahead_restarts_the_motion_instead_of_holding_every_interval_between():
    """A /clock reset to 1000 s used to hold a million intervals at once (and burst them out)."""
    stepper = Stepper(PLANT, TASK, MS)
    player = Player(TASK, MS)
    player.play(SIX)
    entries, commands = played(player, 200 * MS)
    stepper.follow(entries[0][1])
    stepper.receive(commands)
    assert stepper.step()[0].stamp_ns == entries[0][1].set_origin_ns and stepper.t_ns == 201 * MS
    stepper.take_events()
    later = Player(TASK, MS)  # the generator's clock reset to 1000 s: a new grid there
    later.play(SIX)
    entries, commands = played(later, 1000 * NS + 400 * MS, start_ns=1000 * NS)
    stepper.follow(entries[0][1])
    assert "ahead of the motion" in stepper.take_events()[0] and not stepper.started
    stepper.receive([Command(GENERATOR, c.sequence, c.u) for c in commands])
    samples = stepper.step()
    assert stepper.counts["lost"] == 0 and stepper.counts["held"] == 0
    assert samples[0].stamp_ns == entries[0][1].set_origin_ns and len(samples) == len(commands) + 1
    np.testing.assert_array_equal(samples[0].state, entries[0][1].start_state(TASK, PLANT).array)


@pytest.mark.parametrize("request_at_ms, boundary_ns", [(500, 501 * MS), (501, MS + round(4 * NS / 6)),
                                                         (502, MS + round(4 * NS / 6))],
                         ids=["just before", "exactly at", "just after"])
def test_a_new_set_starts_at_the_next_period_boundary(request_at_ms, boundary_ns):
    """6 Hz at 1 kHz from 1 ms: the third boundary (501 ms) is on the sample grid. A set requested before its
    sample went out starts there; one requested once it went out (at, or just after) waits for the next
    boundary (667.67 ms, between samples), where it takes over from the first sample whose hold interval's
    middle is past it."""
    player = Player(TASK, MS)
    player.play(SIX)
    player.due(MS)  # grid and set origin at 1 ms
    player.due(request_at_ms * MS)
    player.play(TWO)
    batch = player.due(1200 * MS)
    (switch,) = batch.announcements
    assert switch.set_origin_ns == boundary_ns and switch.excitation is TWO
    k = int(np.searchsorted(batch.stamps + MS // 2, boundary_ns, side="right"))  # first middle past it
    new, old = batch.excitation[k], batch.excitation[k - 1] if k > 0 else None
    np.testing.assert_allclose(new, TWO.evaluate((batch.stamps[k] + MS / 2 - boundary_ns) * 1e-9)[0], atol=1e-15)
    if old is not None:  # the sample before still holds the old set, at the middle of its interval
        np.testing.assert_allclose(old, SIX.evaluate((batch.stamps[k - 1] + MS / 2 - MS) * 1e-9)[0], atol=1e-15)


def test_a_boundary_between_samples_goes_to_the_sample_whose_middle_is_past_it():
    from dataclasses import replace

    player = Player(TASK, MS)
    player.play(replace(SIX, frequency=6.3))
    player.due(MS)
    player.play(TWO)
    batch = player.due(400 * MS)
    (switch,) = batch.announcements
    boundary = MS + round(NS / 6.3)  # 159.73 ms after the origin
    assert switch.set_origin_ns == boundary
    k = int(np.searchsorted(batch.stamps, boundary - MS // 2))
    first_new = batch.stamps[k]
    assert first_new - MS / 2 <= boundary < first_new + MS / 2  # the middle of its interval is past the boundary
    np.testing.assert_allclose(batch.excitation[k], TWO.evaluate((first_new + MS / 2 - boundary) * 1e-9)[0],
                               atol=1e-15)


def test_a_set_made_for_a_boundary_starts_there_or_is_dropped_never_a_period_late():
    """6 Hz from 1 ms: boundaries at 1 + 166.67 k ms. A re-plan names its boundary: it starts there even with
    another boundary before it; once that boundary's first sample went out, or off the set's boundaries, it is
    dropped and counted, and the running set plays on."""
    player = Player(TASK, MS)
    player.play(SIX)
    player.due(MS)
    player.due(100 * MS)
    third = MS + round(3 * NS / 6)  # 501 ms: the third boundary, two boundaries ahead
    assert player.play(TWO, boundary_ns=third)
    batch = player.due(700 * MS)
    (switch,) = batch.announcements
    assert switch.set_origin_ns == third and switch.excitation is TWO  # not the next boundary (167.67 ms)
    k = int(np.searchsorted(batch.stamps, third))
    np.testing.assert_allclose(batch.excitation[k - 1], SIX.evaluate((third - MS - MS / 2) * 1e-9)[0], atol=1e-15)
    np.testing.assert_allclose(batch.excitation[k], TWO.evaluate(MS / 2 * 1e-9)[0], atol=1e-15)
    # TWO (2 Hz) plays from 501 ms; its boundaries are 501 + 500 k ms. The one at 1001 ms: its sample goes at once
    late = third + NS // 2
    player.due(late)  # published: the sample at 1001 ms is out
    assert not player.play(SIX, boundary_ns=late)
    assert not player.play(SIX, boundary_ns=late + NS // 4)  # between two of TWO's boundaries
    assert player.dropped == {"late": 1, "off_boundary": 1} and player.pending is None
    assert "went out already" in player.events[0] and "not a period boundary" in player.events[1]
    batch = player.due(late + 900 * MS)
    assert batch.announcements == () and np.allclose(batch.excitation, TWO.evaluate(
        (batch.stamps - third + MS / 2) * 1e-9))  # the running set plays on
    # just in time: the boundary's first sample not yet out
    assert player.play(SIX, boundary_ns=third + 2 * NS)  # 2.501 s
    (switch,) = player.due(2600 * MS).announcements
    assert switch.set_origin_ns == third + 2 * NS and switch.excitation is SIX


def test_a_set_made_for_a_boundary_is_dropped_when_the_grid_restarts_before_it():
    player = Player(TASK, MS)
    assert not player.play(TWO, boundary_ns=MS)  # nothing playing: no boundary to make a set for
    player.play(SIX)
    player.due(MS)
    assert player.play(TWO, boundary_ns=MS + round(2 * NS / 6))
    (restart,) = player.due(3 * NS).announcements  # a stall: a new grid, the running set from phase 0
    assert restart.excitation is SIX and restart.grid_origin_ns == 3 * NS
    assert player.dropped == {"off_boundary": 1, "late": 1} and "grid restarted" in player.events[-1]


def test_live_hold_follows_the_offline_simulation_from_the_start():
    """Simulator first: the motion starts with the grid's first sample from the task's start and stays within
    0.02 deg of the offline run (the hold of mid-interval samples is second order)."""
    player = Player(TASK, MS)
    player.play(SIX)
    entries, commands = played(player, 3 * NS)
    stepper, samples = run_stepper(entries, commands)
    stamps = np.array([s.stamp_ns for s in samples])
    assert stamps[0] == entries[0][1].grid_origin_ns and np.all(np.diff(stamps) == MS)
    assert samples[0].state[1] == pytest.approx(2 * math.pi * 6.0 * 0.31)  # the task's start velocity
    theta = np.array([s.state[0] for s in samples])
    error = np.degrees(theta - offline_theta(SIX, (stamps - stamps[0]) * 1e-9))
    assert np.sqrt(np.mean(error ** 2)) < 0.02, np.sqrt(np.mean(error ** 2))
    assert stepper.counts["lost"] == stepper.counts["late"] == stepper.counts["before_start"] == 0


def test_a_simulator_started_after_the_generator_starts_at_the_next_boundary_on_the_generators_clock():
    player = Player(TASK, MS)
    player.play(SIX)
    entries, commands = played(player, 4 * NS)
    join = 1234  # the simulator's first command: 1.234 s into the set, mid-period
    stepper, samples = run_stepper(entries, commands, join_at=join)
    origin = entries[0][1].set_origin_ns
    assert samples[0].stamp_ns == origin + 1500 * MS  # the next boundary on the sample grid (3 periods = 0.5 s)
    assert stepper.counts["before_start"] == 1500 - join
    np.testing.assert_allclose(samples[0].state, TASK.matching(SIX).start_state(PLANT, SIX).array)
    stamps = np.array([s.stamp_ns for s in samples])
    theta = np.array([s.state[0] for s in samples])
    error = np.degrees(theta - offline_theta(SIX, (stamps - stamps[0]) * 1e-9))
    assert np.sqrt(np.mean(error ** 2)) < 0.02


def test_commands_before_the_schedule_wait_for_it():
    """Commands and the schedule arrive on different topics: commands that come first are kept until it does."""
    player = Player(TASK, MS)
    player.play(SIX)
    entries, commands = played(player, NS)
    stepper = Stepper(PLANT, TASK, MS)
    stepper.receive(commands[:100])
    assert stepper.step() == [] and not stepper.started
    stepper.follow(entries[0][1])
    stepper.receive(commands[100:])
    late_schedule = stepper.step()
    _, in_order = run_stepper(entries, commands)
    assert [s.stamp_ns for s in late_schedule] == [s.stamp_ns for s in in_order]
    np.testing.assert_array_equal(late_schedule[-1].state, in_order[-1].state)


def test_lost_commands_are_held_over_and_foreign_ones_rejected():
    player = Player(TASK, MS)
    player.play(SIX)
    entries, commands = played(player, NS)
    kept = commands[:300] + commands[305:]  # 5 lost in transport
    foreign = [Command("/someone_else", k + 1, (1.0, 1.0)) for k in range(50)]
    stepper = Stepper(PLANT, TASK, MS)
    stepper.follow(entries[0][1])
    stepper.receive(kept[:100] + foreign + kept[100:] + kept[200:210])  # and 10 duplicates
    samples = stepper.step()
    assert stepper.counts["lost"] == 5 and stepper.counts["foreign"] == 50 and stepper.counts["late"] == 10
    assert [s.stamp_ns for s in samples] == list(range(samples[0].stamp_ns, samples[-1].stamp_ns + 1, MS))
    assert any("rejecting muscle_excitation from '/someone_else'" in e for e in stepper.take_events())


def test_commands_from_another_process_are_foreign_before_discovery_names_either_node():
    """A foreign flood's sequence numbers overtake the generator's: unnamed, they used to be taken as its own."""
    from dataclasses import replace

    player = Player(TASK, MS)
    player.play(SIX)
    entries, commands = played(player, 200 * MS)
    stepper = Stepper(PLANT, TASK, MS)
    stepper.follow(replace(entries[0][1], source=""))  # the schedule's publisher not named yet either
    own = [Command("", c.sequence, c.u) for c in commands]  # the schedule's process, unnamed
    other = [Command(OTHER_PROCESS + "0a1b", 150 + k, (1.0, 1.0)) for k in range(100)]  # ahead of the generator's
    stepper.receive(own[:100] + other + own[100:])
    samples = stepper.step()
    assert stepper.counts["foreign"] == 100 and stepper.counts["lost"] == 0 and stepper.counts["late"] == 0
    assert all(s.command != (1.0, 1.0) for s in samples) and len(samples) == len(own) + 1


def test_states_are_published_on_the_desired_grid_and_reset_restarts_at_a_boundary():
    player = Player(TASK, MS, desired_every=10)
    player.play(SIX)
    entries, commands = played(player, 2 * NS, start_ns=3 * MS)
    stepper, samples = run_stepper(entries, commands[:700], publish_every=10)
    assert all(s.stamp_ns % (10 * MS) == 0 for s in samples[1:])
    stepper.reset()
    stepper.receive(commands[700:])
    restarted = stepper.step()
    origin = entries[0][1].set_origin_ns
    assert restarted[0].stamp_ns == origin + 1000 * MS  # the first boundary on the grid after 0.7 s
    np.testing.assert_allclose(restarted[0].state, TASK.matching(SIX).start_state(PLANT, SIX).array)


def test_lockstep_moves_the_clock_on_by_windows_as_commands_are_used():
    player = Player(TASK, MS)
    player.play(SIX)
    loop = SimulatorLoop(Stepper(PLANT, TASK, MS), real_time_factor=0.0, publish_clock=True, window_ns=200 * MS)
    assert loop.on_idle(0, ready=False).clock_ns is None  # no generator matched yet: no /clock
    assert loop.on_idle(1, ready=True).clock_ns == MS
    clock, wall, samples = MS, 10, []
    for _ in range(20):  # the generator answers every /clock with the samples due up to it
        batch = player.due(clock)
        if batch is None:
            break
        for entry in batch.announcements:
            loop.on_schedule(_named(entry))
        first = player.published - batch.stamps.size + 1
        out = loop.on_commands([Command(GENERATOR, first + k, tuple(u)) for k, u in enumerate(batch.excitation)],
                               wall)
        samples += out.samples
        if out.clock_ns is not None:
            clock = out.clock_ns
        wall += 1
    assert clock == MS + 20 * 200 * MS  # one window per exchange
    assert samples[0].stamp_ns == MS and samples[-1].stamp_ns > clock - 400 * MS


def test_paced_clock_waits_for_the_first_command_then_runs_and_holds_when_commands_stop():
    loop = SimulatorLoop(Stepper(PLANT, TASK, MS), real_time_factor=1.0, publish_clock=True, window_ns=200 * MS)
    assert loop.on_tick(5 * NS, 0).clock_ns == MS  # frozen until commands come
    loop.on_idle(5 * NS, ready=True)
    out = loop.on_idle(5 * NS + 2 * FIRST_COMMAND_RETRY_NS, ready=True)
    assert out.clock_ns == MS and not out.warnings  # the generator has nothing to play yet (waits for a solve)
    player = Player(TASK, MS)
    player.play(SIX)
    batch = player.due(MS)
    loop.on_schedule(_named(batch.announcements[0]))  # announced, but its first sample was lost
    out = loop.on_idle(5 * NS + 3 * FIRST_COMMAND_RETRY_NS + 1, ready=True)
    assert out.clock_ns == 2 * MS and out.warnings  # time moves on by one period: the generator sends more
    batch = player.due(2 * MS)
    wall = 20 * NS
    loop.on_commands([Command(GENERATOR, 2, tuple(batch.excitation[0]))], wall)
    out = loop.on_tick(wall, 0)
    assert out.samples == []  # the grid's second sample is no start: the motion waits for a period boundary
    assert loop.stepper.counts["before_start"] == 1


def test_paced_physics_follows_the_commands_up_to_the_clock_and_holds_when_they_stop():
    loop = SimulatorLoop(Stepper(PLANT, TASK, MS), real_time_factor=1.0, publish_clock=True, window_ns=200 * MS)
    player = Player(TASK, MS)
    player.play(SIX)
    batch = player.due(MS)
    loop.on_schedule(_named(batch.announcements[0]))
    wall = 20 * NS
    loop.on_commands([Command(GENERATOR, 1, tuple(batch.excitation[0]))], wall)
    out = loop.on_tick(wall, 0)
    assert [s.stamp_ns for s in out.samples] == [MS, 2 * MS]  # the start, then the end of the first interval
    batch = player.due(50 * MS)  # 49 more samples, but the clock has only moved 10 ms
    loop.on_commands([Command(GENERATOR, 2 + k, tuple(u)) for k, u in enumerate(batch.excitation)], wall)
    out = loop.on_tick(wall + 10 * MS, 0)
    assert out.samples[-1].stamp_ns == out.clock_ns + MS == 12 * MS  # not beyond the clock
    # this node stalled for 600 ms: /clock jumps, but the generator has not seen it yet, so nothing is held
    stall = wall + 610 * MS
    out = loop.on_tick(stall, 0)
    assert loop.stepper.counts["held"] == 0 and out.samples[-1].stamp_ns == 51 * MS
    batch = player.due(out.clock_ns)  # the generator answers the jump with every sample due
    loop.on_commands([Command(GENERATOR, 51 + k, tuple(u)) for k, u in enumerate(batch.excitation)], wall)
    out = loop.on_tick(stall + 2 * MS, 0)
    assert loop.stepper.counts["held"] == 0 and out.samples[-1].stamp_ns == batch.stamps[-1] + MS
    # then the generator is gone: ticks every 2 ms find the next command missing; after STALE_NS the last
    # one holds, up to the clock, and keeps holding
    ticks = list(range(stall + 4 * MS, stall + STALE_NS + 100 * MS, 2 * MS))
    held = [loop.on_tick(tick, 0) and loop.stepper.counts["held"] for tick in ticks]
    first = next(i for i, n in enumerate(held) if n)
    missing_from = stall + 2 * MS  # the tick that used the last command found the next one due
    assert ticks[first] - missing_from > STALE_NS >= ticks[first - 1] - missing_from
    assert all(held[first:]) and held[-1] > 0.9 * (ticks[-1] - ticks[first]) // MS
    assert loop.stepper.t_ns + MS > loop.clock_ns


def test_a_schedule_off_the_lockstep_clock_is_refused_with_its_commands_and_the_motion_goes_on():
    """A generator that took another node's /clock (1000 s) for its own announced a grid there: the simulator used
    to move the motion onto it and wait for commands 950 s ahead of its own /clock."""
    player = Player(TASK, MS)
    player.play(SIX)
    loop = SimulatorLoop(Stepper(PLANT, TASK, MS), real_time_factor=0.0, publish_clock=True, window_ns=200 * MS)
    loop.on_idle(1, ready=True)
    clock, samples = MS, []

    def exchange(now, wall=0, commands_first=False):
        batch = player.due(now, wall)
        first = player.published - batch.stamps.size + 1
        commands = [Command(GENERATOR, first + k, tuple(u)) for k, u in enumerate(batch.excitation)]
        outs = [loop.on_commands(commands, 0)] if commands_first else []
        outs += [loop.on_schedule(_named(e)) for e in batch.announcements]
        if not commands_first:
            outs.append(loop.on_commands(commands, 0))
        for out in outs:
            samples.extend(out.samples)
        return outs

    for _ in range(5):
        clock = exchange(clock)[-1].clock_ns or clock
    motion = loop.stepper.t_ns
    refused = exchange(1000 * NS)  # the foreign /clock: a new grid at 1000 s, refused with its sample
    assert "not on this clock" in refused[0].warnings[0] and refused[-1].samples == []
    assert loop.stepper.counts["refused_schedules"] == 1 and loop.stepper.t_ns == motion and loop.stepper.started
    assert player.due(998 * NS, wall_ns=0) is None  # the foreign clock runs down: behind, waited out...
    refused = exchange(998 * NS, CLOCK_RESET_NS + 1)  # ...then a reset there: refused too
    assert "not on this clock" in refused[0].warnings[0] and loop.stepper.counts["refused_schedules"] == 2
    assert player.due(clock, wall_ns=CLOCK_RESET_NS + 2) is None  # this node's clock again: behind, waited out...
    reset_at = clock
    # ...then a reset: a new grid here, whose first command arrives before its schedule entry
    clock = max(o.clock_ns or clock for o in exchange(clock, 2 * CLOCK_RESET_NS + 3, commands_first=True))
    assert player.active.grid_origin_ns == reset_at == loop.stepper.playback.grid_origin_ns
    assert loop.stepper.counts["off_clock"] == 2  # the two refused grids' samples, neither played
    for _ in range(5):
        clock = exchange(clock, CLOCK_RESET_NS + 1)[-1].clock_ns or clock
    stamps = [s.stamp_ns for s in samples]
    assert loop.stepper.t_ns > motion + 500 * MS  # the motion went on, on this node's time line
    assert np.all(np.diff(stamps) > 0) and stamps[-1] < 10 * NS


def test_lockstep_needs_the_clock():
    with pytest.raises(ValueError, match="publish_clock"):
        SimulatorLoop(Stepper(PLANT, TASK, MS), real_time_factor=0.0, publish_clock=False, window_ns=MS)
