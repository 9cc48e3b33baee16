"""Recorded bring-ups hold every message from the motion's first sample (issue 11 item 9), in real time and in
lockstep at 1 kHz, and say exactly what they lack. The facts checked are the DDS publication sequence numbers each
message carries in the file (read with ``mcap``'s reader), the file read whole by ``rosbags``, and the recording's
own metadata against both."""

from __future__ import annotations

import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
import yaml
from fixtures.rosbags_check import check_recording
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from test_recorder import private_environment

from finger_tap.io.bag_directory import BagLayout

pytestmark = [pytest.mark.ros, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[1]
COEFFICIENTS = ROOT / "config" / "coefficients_6hz.yaml"


def bringup(tmp_path: Path, domain: int, record: Path, *args: str) -> str:
    result = subprocess.run(
        [sys.executable, "-m", "finger_tap.cli", "bringup", "--coefficients", str(COEFFICIENTS), "--record",
         str(record), "--run-dir", str(tmp_path / "run"), "--timeout", "300", *args],
        env=private_environment(tmp_path, domain), capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "exit status: recorder 0" in result.stdout, result.stdout
    return result.stdout


def sequences(record: Path) -> tuple[dict[str, list[int]], dict[str, int], np.ndarray, np.ndarray]:
    """Per topic the sequence numbers in the file (one publisher per topic in a bring-up), the recording's own
    'missing' metadata, and the joint_states and desired_joint_states stamps (ns)."""
    mcap = BagLayout.for_input(record).mcap
    found: dict[str, list[int]] = defaultdict(list)
    stamps: dict[str, list[int]] = defaultdict(list)
    with open(mcap, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            found[channel.topic].append(message.sequence)
            if channel.topic in ("/joint_states", "/desired_joint_states"):
                stamps[channel.topic].append(decoded.header.stamp.sec * 10**9 + decoded.header.stamp.nanosec)
        meta = yaml.safe_load(next(m for m in reader.iter_metadata() if m.name == "rosbag2")
                              .metadata["serialized_metadata"])
    missing = yaml.safe_load(meta["custom_data"]["finger_tap.missing_messages"])
    return dict(found), missing, np.array(stamps["/joint_states"]), np.array(stamps["/desired_joint_states"])


def assert_complete_from_the_start(record: Path, period_ns: int) -> None:
    counts = check_recording(record)
    found, missing, joints, desired = sequences(record)
    assert set(found) >= {"/joint_states", "/muscle_states", "/muscle_excitation", "/desired_joint_states", "/clock",
                          "/excitation_schedule"}, set(found)
    for topic, seq in found.items():
        assert len(seq) == counts[topic]
        assert np.all(np.diff(seq) == 1), (topic, "sequence gaps")
        gaps_and_before = seq[0] - 1
        assert missing.get(topic, 0) == gaps_and_before, (topic, missing)  # the metadata says exactly what it lacks
        if topic != "/clock":  # before the motion, paced /clock ticks at its start value before the recorder matched
            assert seq[0] == 1, (topic, "the first messages are missing")
    # joint_states: one every period from the motion's first sample on; the reference from before the first state
    # (at the end the nodes stop one by one: which of them sent the last message is theirs to say, not the recording's)
    assert np.all(np.diff(joints) == period_ns)
    assert desired[0] <= joints[0] and np.all(np.diff(desired) == period_ns)
    assert len(found["/muscle_states"]) == len(found["/joint_states"])


def test_real_time_bringup_records_every_message_from_the_start(tmp_path, ros_domain):
    record = tmp_path / "real_time.mcap"
    out = bringup(tmp_path, ros_domain, record, "--duration", "2")
    assert "every message the publishers sent since it matched them" in out or "lacks" in out, out
    assert_complete_from_the_start(record, 1_000_000)


def test_lockstep_bringup_at_1khz_records_every_message(tmp_path, ros_domain):
    record = tmp_path / "lockstep_bag"
    bringup(tmp_path, ros_domain, record, "--duration", "5", "--real-time-factor", "0", "--publish-rate", "1000")
    assert (record / "metadata.yaml").is_file()
    assert_complete_from_the_start(record, 1_000_000)
    _, missing, joints, _ = sequences(record)
    assert not any(missing.values()), missing
    assert joints[-1] - joints[0] >= 5 * 10**9 - 1_000_000  # all 5 s of motion
