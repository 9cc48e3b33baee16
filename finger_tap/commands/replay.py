"""``finger-tap replay``: a recording (bag directory or MCAP file) in Rerun: saved, in the native viewer, or on the web.

Damage is no traceback: replay reads what is intact (chunk CRCs checked, undecodable messages
dropped), says on stderr what it skipped, and exits 2 only when nothing is readable. The viewer
it starts ends with it (SIGINT, SIGTERM, or its death: :mod:`finger_tap.io.viewer`).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING
from urllib.parse import quote

from finger_tap.errors import InputError

if TYPE_CHECKING:
    from finger_tap.io.bag_reader import Bag

#: Every server replay starts binds this address only.
BIND = "127.0.0.1"
#: Default gRPC port of the server behind ``--serve-web`` (Rerun's own default).
GRPC_PORT = 9876

HELP = "show a recorded run (bag directory or MCAP) in Rerun"
DESCRIPTION = ("Log a finger_tap recording (a rosbag2 bag directory or an .mcap file) to Rerun with the finger_tap "
               "blueprint (theta_d vs theta, u and a per muscle, tendon forces, fibre velocities, cost, the finger "
               "from its URDF) on the sim_time timeline. Reads damaged recordings for what is intact and says what "
               "it skipped; exits 2 only when nothing is readable. Servers bind 127.0.0.1 only.")


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("recording", metavar="BAG", help="recording to replay: a bag directory or an .mcap file")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--save", metavar="FILE.rrd", help="write an .rrd file instead of showing it")
    mode.add_argument("--spawn", action="store_true",
                      help="show it in the native Rerun viewer until the window closes (the default)")
    mode.add_argument("--serve-web", action="store_true", help="serve the web viewer until Ctrl-C or SIGTERM")
    p.add_argument("--port", type=int, default=9090, metavar="P", help="web viewer port for --serve-web (default 9090)")
    p.add_argument("--grpc-port", type=int, default=GRPC_PORT, metavar="P",
                   help=f"port of the data server behind --serve-web (default {GRPC_PORT})")


def web_url(port: int, grpc_port: int) -> str:
    """The address that opens the web viewer on the served recording (not on Rerun's welcome page), on 127.0.0.1
    throughout (Rerun's own log line names localhost), the data URL encoded as Rerun encodes it."""
    return f"http://{BIND}:{port}/?url=" + quote(f"rerun+http://{BIND}:{grpc_port}/proxy", safe="")


def _report(bag: Bag, path: Path) -> int:
    """Print what was read and, on stderr, what was skipped; the number of messages read."""
    counts = ", ".join(f"{t} {n}" for t, n in sorted(bag.counts().items()))
    if any("ends early" in p for p in bag.problems):
        note = " (file ends early: complete records only)"
    elif bag.problems or bag.lost:
        note = " (damaged: intact parts only)"
    else:
        note = ""
    print(f"{path}: {counts or 'no messages'}{note}")
    for line in bag.problems:
        print(f"warning: {path}: {line}", file=sys.stderr)
    if bag.lost:
        lost = ", ".join(f"{t} {n}" for t, n in sorted(bag.lost.items()))
        print(f"warning: {path}: messages in the file that could not be read: {lost}", file=sys.stderr)
    missing = {t: n for t, n in (bag.recorder_missing() or {}).items() if n}
    if missing:
        print(f"warning: {path}: the recorder did not get every message published: "
              + ", ".join(f"{t} {n}" for t, n in sorted(missing.items())), file=sys.stderr)
    return sum(bag.counts().values())


def run(args: argparse.Namespace) -> int:
    from finger_tap.io.bag_reader import read_bag
    from finger_tap.io.rerun_views import rrd_bytes, save_rrd
    from finger_tap.io.runs import run_from_topics
    from finger_tap.io.viewer import Stopped, ViewerProcess, stop_on_signals

    path = Path(args.recording)
    if not path.exists():
        raise InputError(f"BAG: no such file or bag directory {str(path)!r}")
    for flag, port in (("--port", args.port), ("--grpc-port", args.grpc_port)):
        if not 1 <= port <= 65535:
            raise InputError(f"{flag} must be in 1..65535, got {port}")
    if args.serve_web and args.port == args.grpc_port:
        raise InputError("--port and --grpc-port must differ")
    start = time.perf_counter()
    bag = read_bag(path)
    if not _report(bag, path):
        raise InputError(f"{path}: nothing readable (no ROS 2 cdr message could be read)")
    run_data = run_from_topics(bag.topics)
    for topic in bag.topics.values():
        for reason, n in sorted(topic.rejected.items()):
            print(f"warning: {path}: {topic.name}: skipped {n} {reason}{'s' if n > 1 else ''}", file=sys.stderr)
    if args.save:
        out = save_rrd(run_data, args.save, recording_id=path.stem)
        print(f"wrote {out} in {time.perf_counter() - start:.2f} s")
        return 0
    data = rrd_bytes(run_data, recording_id=path.stem)
    if args.serve_web:
        command = ["--serve-web", "--bind", BIND, "--web-viewer-port", str(args.port), "--port", str(args.grpc_port),
                   "-"]
    else:
        command = ["--bind", BIND, "-"]
    try:
        with stop_on_signals(), ViewerProcess(command, stdin=data) as viewer:
            if args.serve_web:
                print(f"serving {web_url(args.port, args.grpc_port)} (Ctrl-C to stop)", flush=True)
            else:
                print(f"viewer running (pid {viewer.pid}); close its window or press Ctrl-C to stop", flush=True)
            status = viewer.wait()
    except Stopped:
        return 0
    return status
