"""rosbag2-compatible recordings: the names the rest of the package (and older callers) import.

The work is split by job: :mod:`finger_tap.io.message_definitions` (the ``ros2msg`` schemas),
:mod:`finger_tap.io.bag_metadata` (QoS, counts, what a recording lacks), :mod:`finger_tap.io.bag_writer`
(MCAP writing, safe against a full disk), :mod:`finger_tap.io.bag_reader` (reading what is intact) and
:mod:`finger_tap.io.bag_directory` (a bag directory or a bare .mcap).
"""

from finger_tap.io.bag_directory import METADATA_FILE, BagLayout
from finger_tap.io.bag_metadata import (
           INFINITE_NS,
           ROSBAG2_METADATA,
           ROSBAG2_METADATA_VERSION,
           QosOffer,
           qos_profiles_yaml,
)
from finger_tap.io.bag_reader import Bag, NotARecordingError, TopicMessages, field_value, read_bag
from finger_tap.io.bag_writer import DEFAULT_CHUNK_SIZE, BagWriter, DiskFullError
from finger_tap.io.message_definitions import message_definition

__all__ = ["DEFAULT_CHUNK_SIZE", "INFINITE_NS", "METADATA_FILE", "ROSBAG2_METADATA", "ROSBAG2_METADATA_VERSION", "Bag",
           "BagLayout", "BagWriter", "DiskFullError", "NotARecordingError", "QosOffer", "TopicMessages", "field_value",
           "message_definition", "qos_profiles_yaml", "read_bag"]
