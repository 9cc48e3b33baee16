"""finger_tap's data contract, in one dependency-free module: names, orders, topics, types, QoS, array layouts.

Every array of the package (coefficient files, CSV columns, messages) orders the muscles
as :data:`MUSCLES` and the state as :data:`STATE_NAMES`. Every topic is a :class:`Topic`:
its name (relative, so it follows the node's namespace, except ``/clock``), its message
type, the QoS its publisher offers (:class:`Qos`, in rosbag2's words), who publishes and
reads it, and the layout of its array if it has one. Nodes, the recorder, replay, the
bring-up, the observer and the test fixtures all take topics from here; the rclpy side
(QoS profiles, codecs) is :mod:`finger_tap.ros`.

Layouts of the ``std_msgs/msg/Float64MultiArray`` topics (row-major, ``layout.dim`` labels
as given; header values come first, counted by ``layout.data_offset``):

- ``muscle_excitation``: dim ``muscle`` (2): u of flexor, extensor, each in [0, 1].
- ``muscle_states``: dims ``muscle`` (2) x ``excitation,activation,fiber_length,fiber_velocity,tendon_force``
  (5); units 1, 1, m, m/s (negative shortening), N.
- ``excitation_coefficients``: header :data:`COEFFICIENT_HEADER` (frequency Hz, amplitude rad), optionally
  followed by the start state :data:`START_HEADER` (the six states at phase 0; absent: the task's start),
  optionally followed by :data:`BOUNDARY_HEADER` (the period boundary of the playing set the set was made
  for, a closed-loop re-plan: played from there or dropped; absent: the next boundary), then dims
  ``muscle`` (2) x ``paper_coefficient`` (2K + 1): [A0, A1..AK, B1..BK] per muscle. The header's length
  (``data_offset``: 2, 4, 8 or 10) says which optional parts it holds; without a layout only 2 and 8
  are told apart.
- ``excitation_schedule``: header :data:`SCHEDULE_HEADER` (the generator's sample grid and the set's phase 0,
  below), then an ``excitation_coefficients`` payload (its own header and coefficients).
- ``tracking_cost``: dim ``J1,J2,J`` (3): effort, tracking and total cost over the last cycles.
- ``replan_stats``: dim :data:`REPLAN_FIELDS` (7): one closed-loop re-plan: its wall time (s), its
  predicted J and the playing set's J from the same state over the same horizon, the boundary it
  was made for (s, the generator's clock), and the optimizer's published, dropped (late) and kept
  (no better than the playing set over the periods after it: not sent) counts so far.

The schedule says when each command holds: the command published as message number
``first_sequence + k`` of the generator's ``muscle_excitation`` publisher (the DDS publication
sequence number) holds from ``grid_origin + k * sample_period``; the set's phase 0 is at
``set_origin``. Times are on the generator's clock (simulation time when it runs on
``/clock``), in integer seconds and nanoseconds.
"""

from __future__ import annotations

from dataclasses import dataclass

#: Muscle order of every array: coefficient files, CSV columns, messages.
MUSCLES = ("flexor", "extensor")
#: State order of every array (:class:`finger_tap.model.state.State`).
STATE_NAMES = ("theta", "omega", "a_flexor", "a_extensor", "lce_flexor", "lce_extensor")
#: The one joint of ``joint_states`` and ``desired_joint_states``.
JOINT = "mcp"
#: Columns of ``muscle_states``, per muscle.
MUSCLE_STATE_FIELDS = ("excitation", "activation", "fiber_length", "fiber_velocity", "tendon_force")
#: Entries of ``tracking_cost``.
COST_FIELDS = ("J1", "J2", "J")
#: Entries of ``replan_stats``.
REPLAN_FIELDS = ("wall_time", "J", "previous_J", "boundary_time", "published", "dropped", "kept")
#: Header of ``excitation_coefficients``: frequency (Hz), amplitude (rad).
COEFFICIENT_HEADER = ("frequency", "amplitude")
#: Optional start state after :data:`COEFFICIENT_HEADER` (rad, rad/s, 1, 1, m, m).
START_HEADER = tuple(f"start_{name}" for name in STATE_NAMES)
#: Optional boundary after the start state (or after :data:`COEFFICIENT_HEADER`): s and ns on the generator's clock.
BOUNDARY_HEADER = ("boundary_sec", "boundary_nanosec")
#: Largest |external torque| the simulator accepts, N m: about three times the flexor's greatest isometric torque
#: (310.5 N x 0.01 m) and 350 times gravity's on the finger; a larger one is an error, rejected and counted.
MAX_EXTERNAL_TORQUE = 10.0
#: Header of ``excitation_schedule``, before its coefficient payload.
SCHEDULE_HEADER = ("grid_origin_sec", "grid_origin_nanosec", "sample_period_ns", "first_sequence",
                   "set_origin_sec", "set_origin_nanosec")


@dataclass(frozen=True)
class Qos:
    """A publisher's offered QoS (keep-last history), in rosbag2's words."""

    reliability: str  #: "reliable" or "best_effort"
    durability: str  #: "volatile" or "transient_local"
    depth: int


#: 1 kHz streams: reliable, deep enough for a lockstep window.
STREAM = Qos("reliable", "volatile", 1000)
#: The last message is kept for late subscribers.
LATCHED = Qos("reliable", "transient_local", 1)
#: Occasional messages (one per cost tick).
SPARSE = Qos("reliable", "volatile", 10)
#: /clock, as simulators publish it.
CLOCK_QOS = Qos("reliable", "volatile", 10)


@dataclass(frozen=True)
class Topic:
    """One topic of the contract."""

    name: str  #: relative (follows the namespace), or absolute (/clock)
    type: str  #: ``package/msg/Type``
    qos: Qos  #: what its publisher offers
    publisher: str  #: node that publishes it
    description: str

    @property
    def base(self) -> str:
        """The last part of the name."""
        return self.name.rsplit("/", 1)[-1]

    @property
    def latched(self) -> bool:
        """Whether late subscribers get the last message (transient local)."""
        return self.qos.durability == "transient_local"


JOINT_STATE = "sensor_msgs/msg/JointState"
ARRAY = "std_msgs/msg/Float64MultiArray"

MUSCLE_EXCITATION = Topic("muscle_excitation", ARRAY, STREAM, "excitation_generator",
                          "u of flexor and extensor, each held for one sample period")
DESIRED_JOINT_STATES = Topic("desired_joint_states", JOINT_STATE, STREAM, "excitation_generator",
                             "joint mcp: theta_d (rad) and its rate (rad/s); stamp = sample time")
EXCITATION_SCHEDULE = Topic("excitation_schedule", ARRAY, LATCHED, "excitation_generator",
                            "the coefficient set being played, its phase 0 and the sample grid")
JOINT_STATES = Topic("joint_states", JOINT_STATE, STREAM, "simulator",
                     "joint mcp: theta (rad), omega (rad/s), effort = net muscle torque (N m); stamp = sim time")
MUSCLE_STATES = Topic("muscle_states", ARRAY, STREAM, "simulator", "per muscle: " + ", ".join(MUSCLE_STATE_FIELDS))
CLOCK = Topic("/clock", "rosgraph_msgs/msg/Clock", CLOCK_QOS, "simulator", "simulation time")
EXCITATION_COEFFICIENTS = Topic("excitation_coefficients", ARRAY, LATCHED, "optimizer",
                                "a coefficient set for the generator to play from its next period boundary")
TRACKING_COST = Topic("tracking_cost", ARRAY, SPARSE, "optimizer", "J1, J2, J over the last cycles")
REPLAN_STATS = Topic("replan_stats", ARRAY, SPARSE, "optimizer",
                     "closed loop: each re-plan's wall time, predicted and previous J, boundary, counts")
EXTERNAL_TORQUE = Topic("external_torque", JOINT_STATE, SPARSE, "finger-tap bringup --perturb (or any node)",
                         "joint mcp: effort = external torque about the MCP joint (N m, flexion positive, |effort| <= "
                         "MAX_EXTERNAL_TORQUE), held from the stamp (0: at once) until the next message")
ROBOT_DESCRIPTION = Topic("robot_description", "std_msgs/msg/String", LATCHED, "simulator",
                          "the finger's URDF (urdf/finger.urdf), for robot_state_publisher, RViz and Foxglove")

#: Every topic of the contract, the ones a recording holds by default.
TOPICS = (JOINT_STATES, DESIRED_JOINT_STATES, MUSCLE_EXCITATION, MUSCLE_STATES, EXCITATION_SCHEDULE,
          EXCITATION_COEFFICIENTS, TRACKING_COST, REPLAN_STATS, EXTERNAL_TORQUE, CLOCK, ROBOT_DESCRIPTION)
#: Topics by their last name component.
BY_BASE = {t.base: t for t in TOPICS}
