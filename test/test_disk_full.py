"""A full disk while writing (issue 11 item 8), without middleware: on a small tmpfs the writer stops with one
DiskFullError, loses nothing it was given, and leaves a finalized recording that rosbags reads whole."""

from __future__ import annotations

import pytest
from fixtures.rosbags_check import check_recording
from fixtures.small_disk import small_tmpfs
from fixtures.synthetic import Samples, resolve, trajectory
from rclpy.serialization import serialize_message

from finger_tap import contract
from finger_tap.io.bag_reader import read_bag
from finger_tap.io.bag_writer import BagWriter, DiskFullError, _Allocator
from finger_tap.io.mcap_bag import QosOffer


def fill(output, samples: Samples, chunk_size: int = 64 * 1024) -> tuple[BagWriter, dict[str, int], DiskFullError]:
    """Write ``samples`` over and over until the disk is full; the writer, what it accepted, and the error."""
    bag = BagWriter(output, chunk_size=chunk_size)
    for name in samples.topics:
        qos = contract.BY_BASE[name.lstrip("/")].qos
        bag.add_topic(resolve(name), contract.BY_BASE[name.lstrip("/")].type,
                      [QosOffer(reliability=qos.reliability, durability=qos.durability, depth=qos.depth)])
    accepted = dict.fromkeys((resolve(n) for n in samples.topics), 0)
    rows = [[(resolve(n), serialize_message(m)) for n, m in samples.row(i)] for i in range(len(samples))]
    t = 0
    with pytest.raises(DiskFullError) as raised:
        while True:
            for row in rows:
                t += 1_000_000
                for name, data in row:
                    accepted[name] += 1  # counted first: the write that finds the disk full keeps its message too
                    bag.write(name, data, t)
    bag.close()  # already stopped: closes without raising again
    return bag, accepted, raised.value


@pytest.mark.parametrize("form", ["run.mcap", "run_bag"])
def test_disk_full_finalizes_and_keeps_every_message(tmp_path, form):
    traj, task = trajectory(1000.0, 0.5)
    with small_tmpfs(tmp_path / "disk", "3m") as disk:
        bag, accepted, error = fill(disk / form, Samples(traj, task, topics=("joint_states", "muscle_states")))
        assert bag.finalized and "finalized" in str(error) and "No space left" in str(error)
        # the message that found the disk full was written too: nothing handed to the writer is lost
        assert check_recording(disk / form) == accepted
        recorded = read_bag(disk / form)
        assert recorded.complete and not recorded.problems
        stopped = recorded.rosbag2_metadata()["custom_data"]["finger_tap.stopped_early"]
        assert stopped.startswith("No space left on device: recording stopped") and stopped in str(error)


def test_disk_full_without_allocation_ahead_keeps_complete_chunks(tmp_path, monkeypatch):
    """A file system that cannot allocate ahead: the failed chunk is cut back; the file stays readable."""
    monkeypatch.setattr(_Allocator, "allocate", lambda self, fd, offset, length: None)
    traj, task = trajectory(1000.0, 0.5)
    with small_tmpfs(tmp_path / "disk", "2m") as disk:
        bag, accepted, error = fill(disk / "run.mcap", Samples(traj, task, topics=("joint_states",)))
        recorded = read_bag(disk / "run.mcap")
        written = recorded.counts()["/joint_states"]
        assert 0 < written <= accepted["/joint_states"]
        if bag.finalized:  # room was left for the summary after the failed chunk was cut back
            assert check_recording(disk / "run.mcap")["/joint_states"] == written
        else:
            assert "not finalized" in str(error) and not recorded.complete
