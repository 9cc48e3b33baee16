"""Damaged recordings (issue 11 item 7): replay reads what is intact, says what it skipped, exits 2 only when
nothing is readable. Expected contents come from the intact file read with ``mcap``'s own reader, never from
finger_tap's."""

from __future__ import annotations

import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fixtures.rosbags_check import check_recording
from fixtures.synthetic import Samples, trajectory, write_bag
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Chunk, MessageIndex
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from finger_tap.cli import main
from finger_tap.io.bag_reader import read_bag
from finger_tap.io.bag_writer import BagWriter
from finger_tap.io.mcap_bag import QosOffer
from finger_tap.io.runs import run_from_topics

SAMPLES = 2001


@pytest.fixture(autouse=True)
def rerun_home(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))


@pytest.fixture(scope="module")
def intact(tmp_path_factory) -> Path:
    """A 2 s recording of every topic in 16 KiB chunks, checked whole with rosbags."""
    traj, task = trajectory(1000.0, 2.0)
    path = tmp_path_factory.mktemp("bag") / "run.mcap"
    write_bag(path, Samples(traj, task), chunk_size=16 * 1024)
    assert check_recording(path)["/joint_states"] == SAMPLES
    return path


def joint_positions(path: Path) -> np.ndarray:
    """position[0] of every joint_states message, by ``mcap``'s reader (the reference)."""
    with open(path, "rb") as f:
        return np.array([m.position[0] for _, _, _, m in make_reader(f, decoder_factories=[DecoderFactory()])
                        .iter_decoded_messages(topics=["/joint_states"], log_time_order=False)])


def chunks(path: Path) -> list[tuple[int, int, dict[int, int]]]:
    """(offset, record length, messages per channel) of each chunk, from ``mcap``'s stream reader."""
    out: list[tuple[int, int, dict[int, int]]] = []
    data = path.read_bytes()
    position = 8
    with open(path, "rb") as f:
        for record in StreamReader(f, skip_magic=False, emit_chunks=True).records:
            if isinstance(record, Chunk):
                while data[position] != Opcode.CHUNK:
                    position += 9 + struct.unpack_from("<Q", data, position + 1)[0]
                out.append((position, 9 + struct.unpack_from("<Q", data, position + 1)[0], {}))
                position += out[-1][1]
            elif isinstance(record, MessageIndex):
                out[-1][2][record.channel_id] = len(record.records)
    return out


def replay(path: Path, capsys, tmp_path: Path) -> tuple[int, str, str]:
    status = main(["replay", str(path), "--save", str(tmp_path / "out.rrd")])
    out = capsys.readouterr()
    return status, out.out, out.err


def theta_replayed(path: Path) -> np.ndarray:
    return run_from_topics(read_bag(path).topics).theta


@pytest.mark.parametrize("missing", [1, 100])
def test_a_file_missing_its_last_bytes_replays_whole(intact, tmp_path, capsys, missing):
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(intact.read_bytes()[:-missing])
    status, _, err = replay(cut, capsys, tmp_path)
    assert status == 0, err
    assert "ends early" in err and "Traceback" not in err
    np.testing.assert_array_equal(theta_replayed(cut), joint_positions(intact))


def test_a_file_cut_in_a_chunk_replays_the_chunks_before(intact, tmp_path, capsys):
    at, length, _ = chunks(intact)[5]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(intact.read_bytes()[:at + length // 2])
    status, _, err = replay(cut, capsys, tmp_path)
    assert status == 0 and "ends early" in err, err
    reference = joint_positions(intact)
    theta = theta_replayed(cut)
    assert 0 < theta.size < reference.size
    np.testing.assert_array_equal(theta, reference[:theta.size])


def test_a_csv_renamed_mcap_is_one_error_line(tmp_path):
    fake = tmp_path / "run.mcap"
    fake.write_text("t,theta\n0.0,0.1\n0.001,0.2\n")
    result = subprocess.run([sys.executable, "-m", "finger_tap.cli", "replay", str(fake), "--save",
                             str(tmp_path / "x.rrd")], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0 and "not an MCAP recording" in result.stderr, result.stderr


def test_a_short_joint_states_payload_is_skipped_and_counted(tmp_path, capsys):
    path = tmp_path / "short.mcap"
    good = []
    with BagWriter(path, chunk_size=8192) as bag:
        bag.add_topic("/joint_states", "sensor_msgs/msg/JointState", [QosOffer()])
        for i in range(200):
            data = serialize_message(JointState(name=["mcp"], position=[i / 100], velocity=[0.0], effort=[0.0]))
            if i == 77:
                data = data[:7]
            else:
                good.append(i / 100)
            bag.write("/joint_states", data, i * 1_000_000)
    status, _, err = replay(path, capsys, tmp_path)
    assert status == 0, err
    assert "skipped 1 7-byte message that does not decode as sensor_msgs/msg/JointState" in err, err
    np.testing.assert_array_equal(theta_replayed(path), good)


@pytest.mark.parametrize("where", ["inside", "length"])
def test_a_damaged_chunk_is_skipped_whole_and_named(intact, tmp_path, capsys, where):
    """64 corrupted bytes in a chunk's data (caught by its CRC), or in its length field (the reader finds the next
    chunk): that chunk's messages are missing, every other one is read, and the warning names the chunk."""
    table = chunks(intact)
    at, length, held = table[3]
    data = bytearray(intact.read_bytes())
    span = slice(at + length // 2, at + length // 2 + 64) if where == "inside" else slice(at + 1, at + 9)
    data[span] = bytes(b ^ 0x5A for b in data[span])
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(data))
    status, _, err = replay(damaged, capsys, tmp_path)
    assert status == 0, err
    assert "Traceback" not in err
    assert (f"skipped the chunk at byte {at}" if where == "inside" else f"skipped bytes {at}..") in err, err
    reference = joint_positions(intact)
    with open(intact, "rb") as f:
        joint_channel = next(c.id for c in make_reader(f).get_summary().channels.values() if c.topic == "/joint_states")
    before = sum(h.get(joint_channel, 0) for _, _, h in table[:3])
    lost = held[joint_channel]
    expected = np.concatenate([reference[:before], reference[before + lost:]])
    np.testing.assert_array_equal(theta_replayed(damaged), expected)
    assert f"/joint_states {lost}" in err


def test_nothing_readable_is_status_2(intact, tmp_path, capsys):
    data = bytearray(intact.read_bytes())
    for at, length, _ in chunks(intact):
        middle = at + length // 2
        data[middle:middle + 8] = bytes(b ^ 0xFF for b in data[middle:middle + 8])
    damaged = tmp_path / "all_bad.mcap"
    damaged.write_bytes(bytes(data))
    status, _, err = replay(damaged, capsys, tmp_path)
    assert status == 2 and "nothing readable" in err, err


def test_replay_reads_a_bag_directory_and_its_mcap(tmp_path, capsys):
    traj, task = trajectory(1000.0, 0.5)
    bag = tmp_path / "run_bag"
    write_bag(bag, Samples(traj, task))
    counts = check_recording(bag)
    assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml", "run_bag_0.mcap"]
    for target in (bag, bag / "run_bag_0.mcap"):
        status, out, err = replay(target, capsys, tmp_path)
        assert status == 0 and not err, err
        assert f"/joint_states {counts['/joint_states']}" in out
    np.testing.assert_array_equal(theta_replayed(bag), traj.theta)


def test_writer_refuses_an_existing_bag_directory(tmp_path):
    folder = tmp_path / "taken"
    folder.mkdir()
    (folder / "something").write_text("x")
    from finger_tap.errors import InputError

    with pytest.raises(InputError, match="already exists"):
        BagWriter(folder)
    shutil.rmtree(folder)
