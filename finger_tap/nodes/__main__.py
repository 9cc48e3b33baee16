"""``python -m finger_tap.nodes NAME [--ros-args ...]``: run one node, exiting 0 on SIGINT/SIGTERM even while starting.

The bring-up and the tests start nodes this way: a signal that arrives during the
imports (numba, scipy: a second or more) ends the process quietly with status 0 instead
of a KeyboardInterrupt traceback; ``rclpy.init`` then takes the signals over.
"""

import importlib
import os
import signal
import sys


def _exit_quietly(signum: int, frame: object) -> None:
    # os._exit, not SystemExit: interpreter shutdown in the middle of an import can wait forever on a
    # thread a half-imported library started (seen once: a node signalled while importing never ended)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


if __name__ == "__main__":
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _exit_quietly)
    from finger_tap.nodes import EXECUTABLES

    if len(sys.argv) < 2 or sys.argv[1] not in EXECUTABLES:
        sys.exit(f"usage: python -m finger_tap.nodes {{{','.join(EXECUTABLES)}}} [--ros-args ...]")
    name = sys.argv.pop(1)
    sys.exit(importlib.import_module(f"finger_tap.nodes.{name}").main())
