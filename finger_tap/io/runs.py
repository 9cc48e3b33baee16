"""A finger_tap run as numpy columns, from an offline :class:`Trajectory` or from recorded topics.

:class:`RunData` is what every view logs (``finger_tap.io.rerun_views``), whatever the source:
an MCAP recording, a live stream of serialized messages, ``simulate``'s or ``study``'s trajectories.
Times are on the simulation-time axis, s (:class:`TimeBase`): joint topics use their header
stamps; the array topics (no header) use their log times, shifted by the median offset between
the joint_states log times and stamps (zero when the recorder ran with ``use_sim_time``). Stamps
on the wall clock (a simulator paced without ``/clock``) count from the first joint_states stamp.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from finger_tap.contract import MUSCLE_STATE_FIELDS, REPLAN_FIELDS
from finger_tap.io.mcap_bag import TopicMessages

if TYPE_CHECKING:  # the model (numba) is not needed to replay a recording
    from finger_tap.model import Trajectory
    from finger_tap.optim.task import Task


def _samples() -> np.ndarray:
    return np.empty(0)


def _pairs() -> np.ndarray:
    return np.empty((0, 2))


def _triples() -> np.ndarray:
    return np.empty((0, 3))


@dataclass(frozen=True, eq=False)
class RunData:
    """Columns of one run (or of one live batch). Per-muscle arrays: columns flexor, extensor."""

    t: np.ndarray = field(default_factory=_samples)  #: s, joint samples
    theta: np.ndarray = field(default_factory=_samples)  #: rad
    t_desired: np.ndarray = field(default_factory=_samples)  #: s
    theta_desired: np.ndarray = field(default_factory=_samples)  #: rad
    t_muscle: np.ndarray = field(default_factory=_samples)  #: s
    excitation: np.ndarray = field(default_factory=_pairs)  #: u, (n, 2)
    activation: np.ndarray = field(default_factory=_pairs)  #: a, (n, 2)
    fiber_velocity: np.ndarray = field(default_factory=_pairs)  #: m/s, (n, 2)
    tendon_force: np.ndarray = field(default_factory=_pairs)  #: N, (n, 2)
    t_cost: np.ndarray = field(default_factory=_samples)  #: s
    cost: np.ndarray = field(default_factory=_triples)  #: J1, J2, J, (n, 3)
    t_replan: np.ndarray = field(default_factory=_samples)  #: s, closed-loop re-plans (replan_stats)
    replan_wall_time: np.ndarray = field(default_factory=_samples)  #: s, each re-plan's
    replan_cost: np.ndarray = field(default_factory=_pairs)  #: predicted J, the playing set's J, (n, 2)
    time_base: TimeBase | None = None  #: how recorded times were mapped (None: offline run)

    def activation_at(self, t: np.ndarray) -> np.ndarray:
        """(len(t), 2) activations interpolated at times t (s); zeros without muscle samples."""
        if self.t_muscle.size == 0:
            return np.zeros((np.size(t), 2))
        return np.column_stack([np.interp(t, self.t_muscle, self.activation[:, k]) for k in range(2)])


#: Stamps after this many seconds since the epoch (2001-09-09) are wall-clock times, not simulation time.
WALL_CLOCK_AFTER = 1e9


@dataclass(frozen=True)
class TimeBase:
    """Recorded times to the sim_time axis (s): t = stamp - stamp_origin = log time - log_origin."""

    stamp_origin: float = 0.0  #: s
    log_origin: float = 0.0  #: s

    @classmethod
    def estimate(cls, stamps: np.ndarray, log_times: np.ndarray) -> TimeBase:
        """From joint_states stamps and log times (s): median log-minus-stamp offset; wall stamps from 0."""
        origin = float(stamps[0]) if stamps[0] > WALL_CLOCK_AFTER else 0.0
        return cls(origin, float(np.median(log_times - stamps)) + origin)

    @classmethod
    def of_log_times(cls, first_log_time: float) -> TimeBase:
        """Without joint_states: log times (s) as they are, or from the first one if on the wall clock."""
        return cls(0.0, first_log_time if first_log_time > WALL_CLOCK_AFTER else 0.0)


def running_cost(traj: Trajectory, task: Task) -> np.ndarray:
    """(n, 3) J1, J2, J of the run so far at each sample of ``traj`` (trapezoid rule, MODEL.md s. 6).

    At the last sample of a whole-cycle run this is the trajectory's own (J1, J2, J).
    """
    squares = np.sum(traj.activation ** 2, axis=1)
    errors = ((traj.theta - traj.theta_desired) / task.amplitude) ** 2
    elapsed = traj.t - traj.t[0]
    out = np.empty((traj.t.size, 3))
    for col, f in enumerate((squares, errors)):
        integral = np.concatenate([[0.0], np.cumsum(0.5 * np.diff(traj.t) * (f[1:] + f[:-1]))])
        out[:, col] = np.divide(integral, elapsed, out=f.astype(float).copy(), where=elapsed > 0)
    out[:, 2] = task.cost(out[:, 0], out[:, 1])
    return out


def run_from_trajectory(traj: Trajectory, task: Task) -> RunData:
    """The views of an offline simulation of ``task``; the cost is the running cost (:func:`running_cost`)."""
    return RunData(
        t=traj.t, theta=traj.theta, t_desired=traj.t, theta_desired=traj.theta_desired,
        t_muscle=traj.t, excitation=traj.excitation, activation=traj.activation,
        fiber_velocity=traj.fiber_velocity, tendon_force=traj.tendon_force,
        t_cost=traj.t, cost=running_cost(traj, task),
    )


def _find(topics: Mapping[str, TopicMessages], name: str) -> TopicMessages | None:
    """The topic called ``name`` in any namespace (exact '/name' first)."""
    for key in (f"/{name}", *sorted(topics)):
        topic = topics.get(key)
        if topic is not None and (key == f"/{name}" or key.endswith(f"/{name}")) and len(topic):
            return topic
    return None


def _stamped(topic: TopicMessages) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(header stamp s, log time s, position[0] rad) of a JointState topic (messages that lack them left out)."""
    c = topic.columns(["header.stamp.sec", "header.stamp.nanosec", "position[0]"])
    stamps = c["header.stamp.sec"] + 1e-9 * c["header.stamp.nanosec"]
    return stamps, c["log_time"] * 1e-9, c["position[0]"]


def run_from_topics(topics: Mapping[str, TopicMessages], time_base: TimeBase | None = None) -> RunData:
    """The views of recorded (or live-buffered) finger_tap topics.

    ``time_base`` maps recorded times to the sim_time axis; None estimates it (:class:`TimeBase`).
    Missing topics give empty columns.
    """
    fields: dict[str, np.ndarray] = {}
    joints = _find(topics, "joint_states")
    if joints is not None:
        stamps, logged, theta = _stamped(joints)
        if stamps.size:
            fields["theta"] = theta
            time_base = time_base or TimeBase.estimate(stamps, logged)
            fields["t"] = stamps - time_base.stamp_origin
    if time_base is None:
        first = min((t.log_times[0] for t in topics.values() if len(t)), default=0)
        time_base = TimeBase.of_log_times(first * 1e-9)
    desired = _find(topics, "desired_joint_states")
    if desired is not None:
        stamps, _, fields["theta_desired"] = _stamped(desired)
        fields["t_desired"] = stamps - time_base.stamp_origin
    muscles = _find(topics, "muscle_states")
    if muscles is not None:
        c = muscles.columns([f"data[{k}]" for k in range(2 * len(MUSCLE_STATE_FIELDS))])
        log_time = c.pop("log_time")
        table = np.column_stack(list(c.values())).reshape(-1, 2, len(MUSCLE_STATE_FIELDS))
        fields["t_muscle"] = log_time * 1e-9 - time_base.log_origin
        for k, name in enumerate(MUSCLE_STATE_FIELDS):
            if name != "fiber_length":
                fields[name] = table[:, :, k]
    cost = _find(topics, "tracking_cost")
    if cost is not None:
        c = cost.columns(["data[0]", "data[1]", "data[2]"])
        fields["t_cost"] = c.pop("log_time") * 1e-9 - time_base.log_origin
        fields["cost"] = np.column_stack(list(c.values()))
    replans = _find(topics, "replan_stats")
    if replans is not None:
        index = {name: f"data[{k}]" for k, name in enumerate(REPLAN_FIELDS)}
        c = replans.columns([index["wall_time"], index["J"], index["previous_J"]])
        fields["t_replan"] = c.pop("log_time") * 1e-9 - time_base.log_origin
        fields["replan_wall_time"] = c[index["wall_time"]]
        fields["replan_cost"] = np.column_stack([c[index["J"]], c[index["previous_J"]]])
    return RunData(time_base=time_base, **fields)
