"""rosbag2's bag metadata: the offered QoS of a topic, per-topic counts, the time span, what a recording lacks.

The same mapping (rosbag2 ``BagMetadata``, version 9) goes into the MCAP file's ``rosbag2``
metadata record (``serialized_metadata``) and, for a bag directory, into ``metadata.yaml``
(under ``rosbag2_bagfile_information``), as ``ros2 bag record -s mcap`` writes both.

What a recording lacks is written in ``custom_data`` (rosbag2's free string map), key
:data:`MISSING_KEY`: a YAML mapping topic -> number of messages that the publishers sent but
the file does not hold (gaps in the DDS publication sequence numbers of each publisher, and the
messages a publisher had sent before the recorder matched it), and :data:`STOPPED_KEY` when the
recording stopped early (disk full), with the reason.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import yaml

#: Name of the metadata record rosbag2 reads (``serialized_metadata`` holds the bag metadata YAML).
ROSBAG2_METADATA = "rosbag2"
#: rosbag2 metadata version whose QoS policies are written as names ("reliable", "keep_last", ...).
ROSBAG2_METADATA_VERSION = 9
#: RMW_DURATION_INFINITE, ns.
INFINITE_NS = 9223372036854775807
#: custom_data key: YAML {topic: messages the publishers sent that the recording does not hold}.
MISSING_KEY = "finger_tap.missing_messages"
#: custom_data key: why the recording stopped before it was told to (absent: it did not).
STOPPED_KEY = "finger_tap.stopped_early"


@dataclass(frozen=True)
class QosOffer:
    """One publisher's offered QoS, in rosbag2's names; durations in ns."""

    history: str = "keep_last"  #: keep_last | keep_all | system_default | unknown
    depth: int = 10
    reliability: str = "reliable"  #: reliable | best_effort | system_default
    durability: str = "volatile"  #: volatile | transient_local | system_default
    deadline: int = INFINITE_NS
    lifespan: int = INFINITE_NS
    liveliness: str = "automatic"  #: automatic | manual_by_topic | system_default
    liveliness_lease_duration: int = INFINITE_NS
    avoid_ros_namespace_conventions: bool = False

    @classmethod
    def of(cls, profile: Any) -> QosOffer:
        """The offer of a publisher's QoS profile as the ROS graph reports it (an rclpy ``QoSProfile``: its
        policies are enums, named as rosbag2 names them in lower case, its durations rclpy Durations)."""
        return cls(
            history=profile.history.name.lower(), depth=int(profile.depth),
            reliability=profile.reliability.name.lower(), durability=profile.durability.name.lower(),
            deadline=profile.deadline.nanoseconds, lifespan=profile.lifespan.nanoseconds,
            liveliness=profile.liveliness.name.lower(),
            liveliness_lease_duration=profile.liveliness_lease_duration.nanoseconds,
            avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
        )

    def as_yaml_node(self) -> dict[str, Any]:
        """The mapping rosbag2 serializes (durations as {sec, nsec})."""
        node: dict[str, Any] = {}
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if name in ("deadline", "lifespan", "liveliness_lease_duration"):
                sec, nsec = divmod(int(value), 1_000_000_000)
                value = {"sec": sec, "nsec": nsec}
            node[name] = value
        return node


def qos_profiles_yaml(offers: Sequence[QosOffer]) -> str:
    """The ``offered_qos_profiles`` string rosbag2 stores per topic (a YAML list, "" when empty)."""
    if not offers:
        return ""
    return yaml.safe_dump([o.as_yaml_node() for o in offers], sort_keys=False, default_flow_style=False)


def ros_distro() -> str:
    """$ROS_DISTRO, or the distribution the installed rclpy wheels belong to."""
    return os.environ.get("ROS_DISTRO", "kilted")


@dataclass
class TopicRecord:
    """One topic of a bag: its rosbag2 topic metadata and how many messages the file holds."""

    name: str
    type_name: str
    qos_yaml: str = ""
    type_hash: str = ""
    count: int = 0

    def as_yaml_node(self) -> dict[str, Any]:
        return {"topic_metadata": {"name": self.name, "type": self.type_name, "serialization_format": "cdr",
                                   "offered_qos_profiles": self.qos_yaml, "type_description_hash": self.type_hash},
                "message_count": self.count}


@dataclass
class BagSummary:
    """What a bag's metadata says: topics with counts, the time span, and (``custom_data``) what it lacks."""

    topics: list[TopicRecord]
    start_ns: int
    end_ns: int
    files: list[str]  #: relative paths of the storage files (one .mcap)
    missing: Mapping[str, int] = field(default_factory=dict)
    stopped_early: str = ""

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics)

    def as_yaml_node(self) -> dict[str, Any]:
        """rosbag2's BagMetadata (version 9)."""
        duration = max(0, self.end_ns - self.start_ns)
        custom = {MISSING_KEY: yaml.safe_dump(dict(sorted(self.missing.items())), default_flow_style=True).strip()}
        if self.stopped_early:
            custom[STOPPED_KEY] = self.stopped_early
        return {
            "version": ROSBAG2_METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": self.start_ns},
            "message_count": self.message_count,
            "topics_with_message_count": [t.as_yaml_node() for t in self.topics],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": list(self.files),
            "files": [{"path": f, "starting_time": {"nanoseconds_since_epoch": self.start_ns},
                       "duration": {"nanoseconds": duration}, "message_count": self.message_count}
                      for f in self.files],
            "custom_data": custom,
            "ros_distro": ros_distro(),
        }

    def serialized(self) -> str:
        """The ``serialized_metadata`` string of the MCAP ``rosbag2`` record."""
        return yaml.safe_dump(self.as_yaml_node(), sort_keys=False)

    def metadata_yaml(self) -> str:
        """The text of a bag directory's ``metadata.yaml``."""
        return yaml.safe_dump({"rosbag2_bagfile_information": self.as_yaml_node()}, sort_keys=False)


def missing_of(meta: Mapping[str, Any] | None) -> dict[str, int] | None:
    """{topic: missing messages} from parsed bag metadata, or None if it does not say."""
    if not meta:
        return None
    text = (meta.get("custom_data") or {}).get(MISSING_KEY)
    if text is None:
        return None
    parsed = yaml.safe_load(text) or {}
    return {str(k): int(v) for k, v in parsed.items()}
