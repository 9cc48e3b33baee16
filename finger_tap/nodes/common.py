"""What every finger_tap node shares: self-describing parameters, counted rejections, and ``main``.

Parameters are declared through :class:`~finger_tap.ros.parameters.NodeParameters`: the
model's own tables validate them (so a node rejects exactly what the CLI rejects) and give
each its descriptor. An invalid value ends the node with one error line and exit status 2
instead of a traceback; so does a ``--params-file`` that does not exist.
"""

from __future__ import annotations

import faulthandler
import os
import signal
import sys
import threading
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import RCLError

from finger_tap.errors import InputError
from finger_tap.model import Plant
from finger_tap.model.plant import PLANT_SCHEMA, plant_from_dict
from finger_tap.optim.task import TASK_SCHEMA, Task, task_from_dict
from finger_tap.ros.messages import Rejections
from finger_tap.ros.parameters import NodeParameters

#: Seconds a node may take to tear down after a signal (ProcessGroup.stop waits 15 s before SIGKILL).
SHUTDOWN_TIMEOUT = 10.0


class FingerTapNode(Node):
    """A Node whose parameters describe themselves and that counts rejected messages (:attr:`rejections`).

    Subclasses declare what they use (:meth:`plant`, :meth:`task`, :meth:`declare`), then call
    :meth:`parameters_done`.
    """

    def __init__(self, name: str, **kwargs: Any):
        super().__init__(name, automatically_declare_parameters_from_overrides=True, **kwargs)
        self.rejections = Rejections(self.get_logger())
        self._node_parameters = NodeParameters(self)

    def plant(self) -> Plant:
        """Declare the plant parameters (read-only) and return the validated plant."""
        return plant_from_dict(self._node_parameters.table(PLANT_SCHEMA), self._node_parameters.source)

    def task(self) -> Task:
        """Declare the task parameters (read-only) and return the validated task."""
        return task_from_dict(self._node_parameters.table(TASK_SCHEMA), self._node_parameters.source)

    def declare(self, name: str, default: Any, description: str, **limits: Any) -> Any:
        """Declare one node parameter (see :meth:`NodeParameters.declare`) and return its value."""
        return self._node_parameters.declare(name, default, description, **limits)

    def declare_rate(self, name: str, default: float, description: str) -> float:
        """Declare a read-only rate parameter, Hz, in (0, 1e5]."""
        value = self.declare(name, default, description, unit="Hz", low=0.0, high=100_000.0)
        if value <= 0.0:
            raise InputError(f"node '{self.get_name()}': '{name}' must be in (0, 1e5] Hz, got {value!r}")
        return value

    def parameters_done(self) -> None:
        """Every parameter is declared: reject unknown model keys, warn about other unknown ones."""
        for name in self._node_parameters.leftovers():
            self.get_logger().warning(f"ignoring unknown parameter '{name}'")

    def close(self) -> None:
        """Log the rejected-message count; subclasses stop their workers here too."""
        self.get_logger().info(self.rejections.summary())


def check_ros_arguments(args: list[str]) -> None:
    """Every ``--params-file`` after ``--ros-args`` exists and is parameter YAML (else one clear InputError).

    rcl would otherwise end the process in a 20-line RCLError traceback.
    """
    from finger_tap.model.parameter_file import read_parameter_file

    ros = args[args.index("--ros-args") + 1:] if "--ros-args" in args else []
    for k, flag in enumerate(ros):
        value = ros[k + 1] if k + 1 < len(ros) else None
        if flag == "--params-file":
            if value is None:
                raise InputError("--params-file needs a file")
            if not os.path.isfile(value):
                raise InputError(f"--params-file {value}: no such file (from {os.getcwd()}; the installed one is "
                                 "$(ros2 pkg prefix finger_tap)/share/finger_tap/config/finger.yaml)")
            read_parameter_file(value)


def main_for(factory: Callable[[], FingerTapNode], args: list[str] | None = None) -> int:
    """Run one node until SIGINT/SIGTERM (exit 0); bad parameters give one error line and exit 2.

    The signals only set a flag (rclpy's own handler would shut the context down under the
    node, whose last log lines then fail to reach /rosout): the spin loop ends, the node
    closes and logs, and the context shuts down last.
    """
    stopping = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, frame: stopping.set())
    args = sys.argv if args is None else args
    try:
        check_ros_arguments(args)
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except RCLError as exc:
        print(f"error: ROS arguments rejected: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    node: FingerTapNode | None = None
    executor = SingleThreadedExecutor()
    try:
        node = factory()
        executor.add_node(node)
        while not stopping.is_set():
            executor.spin_once(timeout_sec=0.1)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        # a teardown that hangs (seen rarely under heavy load) prints every thread's stack to the log and ends
        faulthandler.dump_traceback_later(SHUTDOWN_TIMEOUT, exit=True)
        if node is not None:
            node.close()
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
        faulthandler.cancel_dump_traceback_later()
    return 0
