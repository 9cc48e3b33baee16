"""Floods of bad commands: the 1 kHz loop's rate, gaps, motion and memory under each invalid kind at 5 kHz.

For each kind of test/fixtures/hostile.py on ``muscle_excitation`` (short, nan, range, huge,
garbage, and valid commands from a foreign publisher) the simulator and the generator run at 6 Hz,
real time, while the hostile node publishes at 5 kHz for ``FINGER_TAP_BENCH_FLOOD`` wall s
(default 5; ``FINGER_TAP_BENCH_FLOOD_KINDS="huge nan"`` runs those kinds only): the scenario of
test/test_reliability_ros.py (test/fixtures/flood.py), printed as figures.
Issue 11's targets: rate within 1 % of 1000 Hz, no gap, live vs offline within 0.5 deg,
memory bounded (the simulator's polled queue holds 2000 messages).

``python -m benchmarks bench_flood`` (or ``make bench``). Uses its own ROS_DOMAIN_ID, localhost discovery.
"""

from __future__ import annotations

import os
import signal
import sys
import tempfile
from pathlib import Path

import rclpy

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test"))  # the test fixtures' hostile node
from fixtures.flood import flood_run

from finger_tap.ros.domains import lease_domain
from finger_tap.ros.observer import Observer
from finger_tap.ros.processes import ProcessGroup, ros_environment

KINDS = tuple(os.environ.get("FINGER_TAP_BENCH_FLOOD_KINDS", "short nan range huge garbage foreign").split())


def main() -> None:
    os.environ["ROS_DOMAIN_ID"] = str(lease_domain().domain_id)  # leased until this process ends
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    duration = float(os.environ.get("FINGER_TAP_BENCH_FLOOD", 5))
    print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; 5 kHz for {duration:g} s each")
    print(f"{'kind':>8} {'published':>9} {'samples':>7} {'rate %':>7} {'gaps':>4} {'live-offline deg':>16} "
          f"{'RSS +MB':>7} {'never arrived':>13} {'before match':>12}")
    with tempfile.TemporaryDirectory() as tmp:
        for kind in KINDS:
            rclpy.init()
            observer = Observer("bench_flood_observer")
            group = ProcessGroup(Path(tmp) / kind, ros_environment())
            try:
                run = flood_run(group, observer, Path(tmp) / kind, kind, 5000.0, duration)
            finally:
                group.stop(signal.SIGKILL, grace=1.0)
                observer.close()
                rclpy.try_shutdown()
            print(f"{kind:>8} {run.published:9d} {run.samples:7d} {100 * (run.rate - 1):+7.2f} "
                  f"{len(run.steps - {1_000_000}):4d} {run.agreement.difference_rms:8.4f} rms "
                  f"{run.agreement.difference_max:6.4f} max {run.grown / 1e6:7.1f} {run.never_arrived:13d} "
                  f"{run.before_first_seen:12d}")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
