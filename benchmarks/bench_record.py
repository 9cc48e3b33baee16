"""Recording and replay: 1 kHz joint_states + muscle_states + muscle_excitation for 60 s, drops, CPU; replay to .rrd.

Part 1 starts the recorder node and the synthetic publisher (``test/fixtures/synthetic.py``) as real
processes on a private DDS domain (localhost only), publishes 60 s of the three 1 kHz topics paced
by the wall clock, stops the recorder with SIGINT once every message is acknowledged, and counts
published against written (from the file). Part 2 times ``finger-tap replay --save`` of a 60 s
recording of every finger_tap topic (5 topics at 1 kHz): in-process (read, decode, log) and as a
command. ``FINGER_TAP_BENCH_RECORD_S`` shortens the run (s).
"""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from finger_tap.io.mcap_bag import read_bag
from finger_tap.io.rerun_views import save_rrd
from finger_tap.io.runs import run_from_topics
from finger_tap.ros.domains import lease_domain

FIXTURES = Path(__file__).resolve().parents[1] / "test" / "fixtures"
sys.path.insert(0, str(FIXTURES.parent))  # the test fixtures' synthetic traffic
from fixtures.synthetic import Samples, trajectory, write_bag  # noqa: E402

TOPICS = ("joint_states", "muscle_states", "muscle_excitation")
RATE = 1000.0  #: Hz


def record(duration: float, workdir: Path) -> None:
    """Part 1: live recording; prints published vs written per topic, recorder CPU and peak memory."""
    domain = lease_domain().domain_id  # leased until this process ends
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    path = workdir / "live.mcap"
    recorder = subprocess.Popen([sys.executable, "-m", "finger_tap.nodes.recorder", "--ros-args", "-p",
                                 f"output:={path}", "-p", f"topics:={list(TOPICS)}"],
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                start_new_session=True)
    try:
        pub = subprocess.run([sys.executable, str(FIXTURES / "synthetic.py"), "--rate", str(RATE), "--duration",
                              str(duration), "--topics", *TOPICS], env=env, capture_output=True, text=True,
                             timeout=duration + 300, check=True)
        report = json.loads(pub.stdout.strip().splitlines()[-1])
        recorder.send_signal(signal.SIGINT)
        _, status, usage = os.wait4(recorder.pid, 0)
        recorder.returncode = os.waitstatus_to_exitcode(status)
    finally:
        if recorder.poll() is None:
            os.killpg(recorder.pid, signal.SIGKILL)
        recorder.communicate(timeout=30)
    written = read_bag(path).counts()
    published = report["published"]
    print(f"published for {report['wall_s']:.2f} s wall ({duration:g} s at {RATE:g} Hz per topic); "
          f"recorder exit status {recorder.returncode}")
    for topic in TOPICS:
        n_pub, n_written = published[topic], written.get(f"/{topic}", 0)
        print(f"  {topic:18s} published {n_pub:7d}  written {n_written:7d}  dropped {n_pub - n_written}")
    cpu = usage.ru_utime + usage.ru_stime
    print(f"recorder CPU {cpu:.2f} s = {100 * cpu / report['wall_s']:.1f} % of one core over the publishing time "
          f"(includes start-up and discovery); peak RSS {usage.ru_maxrss / 1024:.0f} MiB; "
          f"file {path.stat().st_size / 2**20:.1f} MiB")


def replay(duration: float, workdir: Path) -> None:
    """Part 2: replay of a recording of every topic to .rrd."""
    traj, params = trajectory(RATE, duration)
    path = workdir / "all_topics.mcap"
    counts = write_bag(path, Samples(traj, params))
    print(f"recording: {sum(counts.values())} messages ({duration:g} s, {path.stat().st_size / 2**20:.1f} MiB)")
    start, cpu = time.perf_counter(), time.process_time()
    bag = read_bag(path)
    read_s = time.perf_counter() - start
    run = run_from_topics(bag.topics)
    columns_s = time.perf_counter() - start - read_s
    save_rrd(run, workdir / "all_topics.rrd")
    total, cpu = time.perf_counter() - start, time.process_time() - cpu
    print(f"replay in-process: {total:.2f} s wall (read {read_s:.2f} s, columns {columns_s:.2f} s, "
          f"Rerun send_columns + save {total - read_s - columns_s:.2f} s), {cpu:.2f} s CPU of this process "
          f"(Rerun's threads included; the rest is waiting for a core); target < 2 s")
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "finger_tap.cli", "replay", str(path), "--save",
                    str(workdir / "cli.rrd")], check=True, capture_output=True)
    print(f"finger-tap replay --save as a command (interpreter start and imports included): "
          f"{time.perf_counter() - start:.2f} s")


def main() -> None:
    duration = float(os.environ.get("FINGER_TAP_BENCH_RECORD_S", "60"))
    with tempfile.TemporaryDirectory() as tmp:
        os.environ.setdefault("XDG_CONFIG_HOME", tmp)  # rerun's analytics settings
        os.environ.setdefault("XDG_DATA_HOME", tmp)
        print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
        record(duration, Path(tmp))
        replay(duration, Path(tmp))
        print(f"load average after: {os.getloadavg()[0]:.2f}; this process: "
              f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB peak")


if __name__ == "__main__":
    main()
