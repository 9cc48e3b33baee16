"""Rerun views of a finger_tap run: one blueprint, one columnar logger, every source.

:func:`send_run` logs a :class:`~finger_tap.io.runs.RunData` with ``rr.send_columns`` on the
``sim_time`` timeline (durations, s). The same call serves ``finger-tap replay`` (an MCAP file),
``simulate --rrd`` / ``study --rrd`` (offline trajectories, :func:`save_rrd`, :func:`save_rrds`) and the live stream
(:class:`LiveStream`, used by the recorder node for ``bringup --rerun``), which sends each batch
of received messages as it comes.

Views (:func:`blueprint`): theta_d vs theta; u and a of the flexor; of the extensor; tendon
forces; fibre velocities; the cost J1, J2, J; the closed loop's re-plans (``replan_stats``: each
re-plan's wall time, and its predicted J beside the playing set's from the same state); and a 3D
view of the finger: the URDF the nodes
publish on ``robot_description`` (``urdf/finger.urdf``, loaded with Rerun's URDF support), its
joint ``mcp`` turned by the recorded angle (x forward, z up, flexion turns the tip down), the
segment's axis, and the two muscle lines coloured by activation (blue at 0 to red at 1).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from finger_tap.errors import InputError
from finger_tap.io.mcap_bag import TopicMessages, message_definition
from finger_tap.io.runs import RunData, TimeBase, run_from_topics
from finger_tap.io.urdf import JOINT, urdf_path

APPLICATION_ID = "finger_tap"
TIMELINE = "sim_time"
#: Drawing of the finger, m: segment length (the URDF's), hand length, muscle insertion and lever offsets.
FINGER_LENGTH = 0.088
HAND_LENGTH = 0.08
INSERTION = 0.02
LEVER = 0.01
SEGMENT_COLOR = (230, 200, 170)
#: The 3D view's camera, m: from the finger's left side, far enough back that the hand and the finger turned
#: anywhere in the joint's range fit in the view's third of the window.
EYE, LOOK_AT = (0.0, -0.4, 0.0), (0.0, 0.0, 0.0)
#: Entity of the mcp joint's transforms (named frames metacarpal -> proximal_phalanx, as the URDF loader names them).
JOINT_ENTITY = "finger/joints/mcp"

#: entity -> (legend name, RGB) of every plotted series.
SERIES = {
    "plots/angle/theta_d": ("theta_d", (160, 160, 160)),
    "plots/angle/theta": ("theta", (255, 200, 40)),
    "plots/flexor/u": ("u flexor", (80, 160, 255)),
    "plots/flexor/a": ("a flexor", (255, 90, 90)),
    "plots/extensor/u": ("u extensor", (80, 160, 255)),
    "plots/extensor/a": ("a extensor", (255, 90, 90)),
    "plots/force/flexor": ("flexor", (80, 220, 120)),
    "plots/force/extensor": ("extensor", (230, 120, 255)),
    "plots/fiber_velocity/flexor": ("flexor", (80, 220, 120)),
    "plots/fiber_velocity/extensor": ("extensor", (230, 120, 255)),
    "plots/cost/J1": ("J1 effort", (80, 160, 255)),
    "plots/cost/J2": ("J2 tracking", (255, 200, 40)),
    "plots/cost/J": ("J", (255, 90, 90)),
    "plots/replan/wall_time": ("wall time (ms)", (80, 220, 120)),
    "plots/replan_cost/J": ("re-plan J", (255, 90, 90)),
    "plots/replan_cost/previous_J": ("playing set's J", (160, 160, 160)),
}

#: (origin, title) of the plot views, in grid order (2 columns).
PLOTS = (
    ("/plots/angle", "theta_d vs theta (rad)"),
    ("/plots/flexor", "flexor: u and a"),
    ("/plots/extensor", "extensor: u and a"),
    ("/plots/force", "tendon force (N)"),
    ("/plots/fiber_velocity", "fibre velocity (m/s)"),
    ("/plots/cost", "cost J1, J2, J"),
    ("/plots/replan", "re-plan wall time (ms)"),
    ("/plots/replan_cost", "re-plan: predicted J vs the playing set's"),
)


def blueprint() -> rrb.Blueprint:
    """The finger 3D view beside a 4 x 2 grid of plots; side panels collapsed."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(
                origin="/finger", name="finger (MCP joint)",
                eye_controls=rrb.archetypes.EyeControls3D(  # from the side: the hand and the finger's whole range
                    position=EYE, look_target=LOOK_AT, eye_up=(0.0, 0.0, 1.0)),
                line_grid=rrb.archetypes.LineGrid3D(visible=True, spacing=0.02,
                                                    plane=rr.components.Plane3D((0.0, 1.0, 0.0))),
            ),
            rrb.Grid(*(rrb.TimeSeriesView(origin=o, name=n) for o, n in PLOTS), grid_columns=2),
            column_shares=[1, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=TIMELINE, play_state="following"),
    )


def log_styles(rec: rr.RecordingStream) -> None:
    """Static series names and colours, the 3D view's axes, and the finger's URDF."""
    for path, (name, color) in SERIES.items():
        rec.log(path, rr.SeriesLines(names=name, colors=color, widths=2.0), static=True)
    rec.log("finger", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    tree = finger_urdf()
    tree.log_urdf_to_recording(rec)
    for name in ("segment", "flexor", "extensor"):  # drawn in the hand's frame, the URDF's root link
        rec.log(f"finger/{name}", rr.CoordinateFrame(tree.root_link().name), static=True)


def finger_urdf() -> rr.urdf.UrdfTree:
    """The finger's URDF as Rerun loads it, under the ``finger`` entity."""
    return rr.urdf.UrdfTree.from_file_path(urdf_path(), entity_path_prefix="finger")


def joint_columns(theta: np.ndarray) -> rr.ComponentColumnList:
    """Transform3D columns of the mcp joint at angles ``theta`` (rad, not clamped: the model has no limits)."""
    joint = finger_urdf().get_joint_by_name(JOINT)
    if joint is None:
        raise InputError(f"{urdf_path()}: no joint named {JOINT!r}")
    return joint.compute_transform_columns(np.asarray(theta, dtype=float).tolist(), clamp=False)


def activation_colors(a: np.ndarray) -> np.ndarray:
    """(n, 3) uint8 RGB for activations a in [0, 1]: blue (0) to red (1)."""
    a = np.clip(np.asarray(a, dtype=float), 0.0, 1.0)
    return np.column_stack([40 + 215 * a, 60 * (1 - a) + 40, 255 * (1 - a) + 40 * a]).astype(np.uint8)


def finger_strips(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(segment, flexor line, extensor line) strips, each (n, 2, 3) m, for MCP angles theta (rad)."""
    theta = np.asarray(theta, dtype=float)
    along = np.stack([np.cos(theta), np.zeros_like(theta), -np.sin(theta)], axis=-1)
    palmar = np.stack([-np.sin(theta), np.zeros_like(theta), -np.cos(theta)], axis=-1)
    n = theta.size
    segment = np.stack([np.zeros((n, 3)), FINGER_LENGTH * along], axis=1)
    lines = []
    for side in (1.0, -1.0):  # flexor on the palmar side, extensor on the dorsal side
        origin = np.broadcast_to([-HAND_LENGTH, 0.0, -side * LEVER], (n, 3))
        lines.append(np.stack([origin, INSERTION * along + side * LEVER * palmar], axis=1))
    return segment, lines[0], lines[1]


def _time(t: np.ndarray) -> list[rr.TimeColumn]:
    return [rr.TimeColumn(TIMELINE, duration=np.asarray(t, dtype=float))]


def _scalars(rec: rr.RecordingStream, path: str, t: np.ndarray, values: np.ndarray) -> None:
    if np.size(t):
        rec.send_columns(path, indexes=_time(t), columns=rr.Scalars.columns(scalars=np.asarray(values, float)))


def send_run(run: RunData, rec: rr.RecordingStream) -> None:
    """Log every column of ``run`` (a whole run or a live batch) in one ``send_columns`` per entity."""
    _scalars(rec, "plots/angle/theta_d", run.t_desired, run.theta_desired)
    _scalars(rec, "plots/angle/theta", run.t, run.theta)
    for k, muscle in enumerate(("flexor", "extensor")):
        _scalars(rec, f"plots/{muscle}/u", run.t_muscle, run.excitation[:, k])
        _scalars(rec, f"plots/{muscle}/a", run.t_muscle, run.activation[:, k])
        _scalars(rec, f"plots/force/{muscle}", run.t_muscle, run.tendon_force[:, k])
        _scalars(rec, f"plots/fiber_velocity/{muscle}", run.t_muscle, run.fiber_velocity[:, k])
    for k, name in enumerate(("J1", "J2", "J")):
        _scalars(rec, f"plots/cost/{name}", run.t_cost, run.cost[:, k])
    _scalars(rec, "plots/replan/wall_time", run.t_replan, run.replan_wall_time * 1e3)
    for k, name in enumerate(("J", "previous_J")):
        _scalars(rec, f"plots/replan_cost/{name}", run.t_replan, run.replan_cost[:, k])
    if run.t.size:
        rec.send_columns(JOINT_ENTITY, indexes=_time(run.t), columns=joint_columns(run.theta))
        segment, flexor, extensor = finger_strips(run.theta)
        a = run.activation_at(run.t)
        colors = (np.broadcast_to(np.array(SEGMENT_COLOR, np.uint8), (run.t.size, 3)),
                  activation_colors(a[:, 0]), activation_colors(a[:, 1]))
        for name, strips, radius, color in zip(("segment", "flexor", "extensor"), (segment, flexor, extensor),
                                               (0.0015, 0.002, 0.002), colors, strict=True):
            columns = rr.LineStrips3D.columns(strips=strips, radii=np.full(run.t.size, radius), colors=color)
            rec.send_columns(f"finger/{name}", indexes=_time(run.t),
                             columns=columns.partition(np.ones(run.t.size, int)))


def recording(recording_id: str | None = None) -> rr.RecordingStream:
    """A new finger_tap recording stream (not the global one)."""
    return rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)


def log_run(run: RunData, rec: rr.RecordingStream) -> None:
    """Blueprint, styles and data of a whole run."""
    rec.send_blueprint(blueprint())
    log_styles(rec)
    send_run(run, rec)


def save_rrd(run: RunData, path: str | os.PathLike, recording_id: str | None = None) -> Path:
    """Write ``run`` with its blueprint to an .rrd file; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = recording(recording_id or path.stem)
    rec.save(path, default_blueprint=blueprint())
    log_run(run, rec)
    rec.flush()
    rec.disconnect()
    return path


def save_rrds(runs: Mapping[str, RunData], path: str | os.PathLike) -> Path:
    """Write several runs to one .rrd, one recording each (recording id = key), via ``rerun rrd merge``."""
    path = Path(path)
    if len(runs) == 1:
        [(name, run)] = runs.items()
        return save_rrd(run, path, recording_id=name)
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        parts = [str(save_rrd(run, Path(tmp) / f"{k}.rrd", recording_id=name))
                 for k, (name, run) in enumerate(runs.items())]
        subprocess.run([rerun_cli(), "rrd", "merge", *parts, "-o", str(path)], check=True, capture_output=True)
    return path


def rerun_cli() -> str:
    """The ``rerun`` executable installed beside this interpreter (or on PATH)."""
    local = Path(sys.executable).with_name("rerun")
    found = str(local) if local.exists() else shutil.which("rerun")
    if found is None:
        raise InputError("the 'rerun' executable (rerun-sdk) is not installed")
    return found


def rrd_bytes(run: RunData, recording_id: str | None = None) -> bytes:
    """``run`` with its blueprint as the bytes of an .rrd stream."""
    rec = recording(recording_id)
    memory = rec.memory_recording()
    log_run(run, rec)
    rec.flush()
    return memory.drain_as_bytes()


class LiveStream:
    """Streams received serialized messages to a running Rerun viewer, one batch per ``period``.

    The recorder pushes every message; :meth:`flush` (called every ``period`` s) turns the batch
    into :class:`RunData` with the same code as a replay and sends it.
    """

    period = 0.2  #: s between batches

    def __init__(self, rec: rr.RecordingStream) -> None:
        self.rec = rec
        rec.send_blueprint(blueprint())
        log_styles(rec)
        self._topics: dict[str, TopicMessages] = {}
        self._time_base: TimeBase | None = None

    @classmethod
    def connect(cls, url: str) -> LiveStream:
        """A live stream to the viewer (or gRPC proxy) at ``url``, e.g. ``rerun+http://127.0.0.1:9876/proxy``."""
        rec = recording()
        rec.connect_grpc(url, default_blueprint=blueprint())
        return cls(rec)

    def add_topic(self, name: str, type_name: str) -> None:
        """Accept messages of a topic from now on."""
        self._topics.setdefault(name, TopicMessages(name, type_name, message_definition(type_name)))

    def push(self, topic: str, data: bytes, log_time: int) -> None:
        """Buffer one message (log time ns)."""
        buffer = self._topics[topic]
        buffer.log_times.append(log_time)
        buffer.payloads.append(data)

    def flush(self) -> None:
        """Send the buffered batch, if any, and start a new one."""
        if not any(len(t) for t in self._topics.values()):
            return
        run = run_from_topics(self._topics, self._time_base)
        if run.t.size:  # fixed by the first batch with joint_states
            self._time_base = run.time_base
        send_run(run, self.rec)
        for topic in self._topics.values():
            topic.log_times.clear()
            topic.payloads.clear()
