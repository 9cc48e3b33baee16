"""The optimizer's closed loop, ROS-free: when to re-plan, from which predicted state, and whether a plan is in time.

Ahead of every ``every``-th period boundary of the set the generator plays, the optimizer
re-plans the coefficients from the state it predicts for that boundary. The prediction
integrates, from the latest observed state (``joint_states`` and ``muscle_states`` of one
sample), the very commands the generator will send until the boundary (its series at the
middle of each sample interval, clipped to [0, 1]) under the simulator's zero-order hold
(:func:`~finger_tap.model.simulation.integrate_held`): without a disturbance it is the
simulator's own state, bit for bit. The new set starts with the first sample whose interval's
middle is at or past the boundary (:class:`~finger_tap.loop.playback.Player`), so that sample's stamp
is where the plan starts, at theta_d's phase of its offset from the boundary.

A plan must reach the generator before that sample: :meth:`Scheduler.in_time` says whether it
still can (with a margin for transport), and a late one is dropped and counted, never applied a
period late from a state it was not made for.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from finger_tap.loop.playback import Playback
from finger_tap.loop.stepper import hold_steps
from finger_tap.model import Plant, State
from finger_tap.model.simulation import integrate_held, load_stream_kernels
from finger_tap.optim.replan import load_replan_kernels
from finger_tap.optim.task import Task

NS = 1_000_000_000


@dataclass(frozen=True, eq=False)
class Observation:
    """The latest observed state: its stamp (ns, the generator's clock) and the six states."""

    stamp_ns: int
    state: np.ndarray  #: (6,) STATE_NAMES order


@dataclass(frozen=True)
class Target:
    """A boundary to re-plan for: where the new set's phase 0 is, and the first sample it holds."""

    boundary_ns: int  #: the set's period boundary, ns
    first_sample_ns: int  #: stamp of the first sample of the new set (its middle past the boundary), ns

    @property
    def phase(self) -> float:
        """Offset of the plan's start from the boundary, s (theta_d's phase there; within half a sample)."""
        return (self.first_sample_ns - self.boundary_ns) * 1e-9


def load_kernels(plant: Plant, task: Task) -> float:
    """Load (or compile) every kernel the closed loop runs, the prediction's and the re-plan's, before its first
    deadline; the wall time, s."""
    substeps, h = hold_steps(plant, NS // 1000)  # the kernels' types, whatever the sample period
    load_stream_kernels(plant, substeps, h)
    return load_replan_kernels(plant, task)


class Scheduler:
    """Which boundary comes next, when to start its re-plan, the state predicted there, whether a plan is in time.

    ``every``: re-plan every this many periods; ``lead_ns``: start a re-plan this long (sim
    time) before the boundary's first sample; ``margin_ns``: a plan published later than this
    before that sample is late (dropped).
    """

    def __init__(self, plant: Plant, *, every: int, lead_ns: int, margin_ns: int):
        if every < 1 or lead_ns <= margin_ns or margin_ns < 0:
            raise ValueError("every >= 1 and 0 <= margin_ns < lead_ns are required")
        self.plant = plant
        self.every = int(every)
        self.lead_ns = int(lead_ns)
        self.margin_ns = int(margin_ns)
        self.planned: set[int] = set()  #: boundaries a re-plan was started for
        self.counts: Counter[str] = Counter()  #: started, published, dropped_late, kept (by the optimizer node)

    def target(self, playback: Playback, now_ns: int) -> Target | None:
        """The boundary to re-plan for now (its re-plan not started yet, its first sample within ``lead_ns``), or None.

        Boundaries are counted from the set's phase 0; every ``every``-th one after it is re-planned.
        """
        if playback.excitation is None:
            return None
        period = playback.period_ns
        cycles = math.floor((now_ns - playback.set_origin_ns) / period) + 1
        cycles += (-cycles) % self.every
        boundary = playback.set_origin_ns + round(cycles * period)
        target = Target(boundary, playback.first_sample(boundary))
        if target.boundary_ns in self.planned or target.first_sample_ns - now_ns > self.lead_ns:
            return None
        if target.first_sample_ns - now_ns <= self.margin_ns:  # too close already: the next one
            return None
        self.planned.add(target.boundary_ns)
        self.counts["started"] += 1
        return target

    def predict(self, playback: Playback, observation: Observation, target: Target) -> State:
        """The state at the target's first sample: the observed state carried forward under the commands the
        generator sends until then (raises ValueError if the observation is not on the sample grid before it)."""
        T = playback.sample_period_ns
        steps, rest = divmod(target.first_sample_ns - observation.stamp_ns, T)
        if rest or steps < 0:
            raise ValueError(f"observation at {observation.stamp_ns} ns is not on the sample grid before "
                             f"{target.first_sample_ns} ns")
        if steps == 0:
            return State(observation.state)
        stamps = observation.stamp_ns + T * np.arange(steps)
        u = np.clip(playback.excitation.evaluate((stamps - playback.set_origin_ns + T / 2) * 1e-9), 0.0, 1.0)
        substeps, h = hold_steps(self.plant, T)  # as the simulator integrates them
        return State(integrate_held(self.plant.packed, observation.state, u, substeps, h)[-1])

    def in_time(self, target: Target, now_ns: int) -> bool:
        """Whether a plan published at ``now_ns`` (sim time) still reaches the generator before the target's first
        sample; counts it as published or dropped."""
        ok = target.first_sample_ns - now_ns > self.margin_ns
        self.counts["published" if ok else "dropped_late"] += 1
        return ok
