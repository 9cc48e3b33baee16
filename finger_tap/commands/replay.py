"""``finger-tap replay``: an MCAP recording in Rerun (saved, in a spawned viewer, or served on the web)."""

from __future__ import annotations

import argparse
import subprocess
import time
from pathlib import Path

from finger_tap.errors import InputError

#: Every server replay starts binds this address only.
BIND = "127.0.0.1"


HELP = "show a recorded run (MCAP) in Rerun"
DESCRIPTION = ("Log a finger_tap MCAP recording to Rerun with the finger_tap blueprint (theta_d vs theta, u and a per "
               "muscle, tendon forces, fibre velocities, cost, 3D finger) on the sim_time timeline. Reads recordings "
               "cut short by a killed recorder up to their last complete chunk. Servers bind 127.0.0.1 only.")


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("mcap", metavar="FILE.mcap", help="recording to replay")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--save", metavar="FILE.rrd", help="write an .rrd file instead of showing it")
    mode.add_argument("--spawn", action="store_true", help="open the native Rerun viewer (the default)")
    mode.add_argument("--serve-web", action="store_true", help="serve the web viewer until Ctrl-C")
    p.add_argument("--port", type=int, default=9090, metavar="P", help="web viewer port for --serve-web (default 9090)")


def run(args: argparse.Namespace) -> int:
    from finger_tap.io.mcap_bag import read_bag
    from finger_tap.io.rerun_views import rerun_cli, rrd_bytes, save_rrd
    from finger_tap.io.runs import run_from_topics

    path = Path(args.mcap)
    if not path.is_file():
        raise InputError(f"FILE.mcap: no such file {str(path)!r}")
    if not 1 <= args.port <= 65535:
        raise InputError(f"--port must be in 1..65535, got {args.port}")
    start = time.perf_counter()
    bag = read_bag(path)
    if not bag.topics:
        raise InputError(f"{path}: no ROS 2 (cdr) messages in this file")
    run_data = run_from_topics(bag.topics)
    note = "" if bag.complete else " (file ends early: recorder killed; complete chunks only)"
    counts = ", ".join(f"{t} {n}" for t, n in sorted(bag.counts().items()))
    print(f"{path}: {counts}{note}")
    if args.save:
        out = save_rrd(run_data, args.save, recording_id=path.stem)
        print(f"wrote {out} in {time.perf_counter() - start:.2f} s")
        return 0
    data = rrd_bytes(run_data, recording_id=path.stem)
    if args.serve_web:
        command = [rerun_cli(), "--serve-web", "--bind", BIND, "--web-viewer-port", str(args.port), "-"]
        print(f"serving http://{BIND}:{args.port} (Ctrl-C to stop)", flush=True)
        viewer = subprocess.Popen(command, stdin=subprocess.PIPE)
        assert viewer.stdin is not None
        viewer.stdin.write(data)
        viewer.stdin.close()
        try:
            return viewer.wait()
        except KeyboardInterrupt:
            viewer.terminate()
            viewer.wait()
            return 0
    viewer = subprocess.Popen([rerun_cli(), "--bind", BIND, "-"],
                              stdin=subprocess.PIPE, start_new_session=True)
    assert viewer.stdin is not None
    viewer.stdin.write(data)
    viewer.stdin.close()
    print(f"viewer started (pid {viewer.pid})")
    return 0
