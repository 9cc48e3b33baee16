"""What every finger_tap node shares: model parameters, QoS, draining subscriptions, and ``main``.

Model parameters are declared with their dotted names (``finger.inertia``, ...) and turned
into :class:`~finger_tap.model.Parameters` by the model's own ``from_dict``, so a node
validates exactly as the CLI does; an invalid value ends the node with one error line
and exit status 2 instead of a traceback.
"""

from __future__ import annotations

import faulthandler
import math
import signal
import sys
import threading
from collections.abc import Callable
from typing import Any, TypeVar

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.callback_groups import CallbackGroup
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription

from finger_tap.errors import InputError
from finger_tap.model.parameters import SCHEMA, ParameterError, Parameters, from_dict
from finger_tap.ros.messages import Rejections

#: 1 kHz streams (muscle_excitation, joint_states, ...): reliable, deep enough for a lockstep window.
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
#: Streams a node takes on its own timer (:class:`PolledCallbackGroup`): 10 s at 1 kHz between two reads.
POLLED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10_000, reliability=ReliabilityPolicy.RELIABLE)
#: Monitoring streams taken on a timer (the optimizer's live cost): best effort, so a monitor that reads
#: late never holds up the loop it watches (a reliable reader that falls behind makes the publisher wait
#: for its acknowledgements and, in lockstep at 1 kHz, fail to publish).
MONITOR_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10_000, reliability=ReliabilityPolicy.BEST_EFFORT)
#: excitation_coefficients: the last set is kept for late subscribers.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Seconds a node may take to tear down after a signal (ProcessGroup.stop waits 15 s before SIGKILL).
SHUTDOWN_TIMEOUT = 10.0
#: Sections of the model parameters (the first part of their dotted names).
MODEL_SECTIONS = frozenset(name.split(".", 1)[0] for name in SCHEMA)

M = TypeVar("M")


class FingerTapNode(Node):
    """A Node that reads the model parameters and counts rejected messages (:attr:`rejections`)."""

    def __init__(self, name: str, **kwargs: Any):
        super().__init__(name, **kwargs)
        self.rejections = Rejections(self.get_logger())
        self.params = self._model_parameters()

    def _model_parameters(self) -> Parameters:
        """Declare every model parameter (read-only, int or double) and validate them together."""
        source = f"node '{self.get_name()}'"
        unknown = sorted(n for n in self._parameter_overrides
                         if n.split(".", 1)[0] in MODEL_SECTIONS and n not in SCHEMA)
        if unknown:
            raise ParameterError(f"{source}: unknown parameter '{unknown[0]}' (known: {', '.join(sorted(SCHEMA))})")
        descriptor = ParameterDescriptor(read_only=True, dynamic_typing=True)
        values = {name: self.declare_parameter(name, spec.default, descriptor).value for name, spec in SCHEMA.items()}
        return from_dict(values, source)

    def declare(self, name: str, default: Any, description: str, read_only: bool = True) -> Any:
        """Declare one node parameter and return its value (``description`` should give the unit).

        A settable one (``read_only=False``) accepts an int for a double (``ros2 param set ... 5``).
        """
        descriptor = ParameterDescriptor(description=description, read_only=read_only, dynamic_typing=not read_only)
        return self.declare_parameter(name, default, descriptor).value

    def declare_rate(self, name: str, default: float, description: str) -> float:
        """Declare a read-only rate parameter, Hz, checked to be in (0, 1e5]."""
        value = float(self.declare(name, default, description))
        if not (math.isfinite(value) and 0.0 < value <= 100_000.0):
            raise ParameterError(f"node '{self.get_name()}': '{name}' must be in (0, 1e5] Hz, got {value!r}")
        return value

    def close(self) -> None:
        """Log the rejected-message count; subclasses stop their workers here too."""
        self.get_logger().info(self.rejections.summary())


def drain(subscription: Subscription, first: M, handle: Callable[[M], None]) -> None:
    """Handle ``first`` and then every message already waiting on ``subscription``, in order.

    One executor wake-up then serves a burst (a lockstep window) instead of one message,
    which is what makes 1 kHz streams affordable in Python.
    """
    handle(first)
    take_waiting(subscription, handle)


def take_waiting(subscription: Subscription, handle: Callable[[M], None]) -> int:
    """Handle every message waiting on ``subscription`` (serialized if it is ``raw``), in order; how many."""
    count = 0
    with subscription.handle:
        while (taken := subscription.handle.take_message(subscription.msg_type, subscription.raw)) is not None:
            handle(taken[0])
            count += 1
    return count


class PolledCallbackGroup(CallbackGroup):
    """Subscriptions the executor never waits on: their node takes their messages itself (:func:`take_waiting`).

    For streams read at a low rate (a monitor at 10 Hz of 1 kHz samples): the executor
    does not wake for each message, which in rclpy costs more than the message itself.
    Their QoS depth must hold everything that arrives between two reads.
    """

    def can_execute(self, entity: object) -> bool:
        return False

    def beginning_execution(self, entity: object) -> bool:
        return False

    def ending_execution(self, entity: object) -> None:
        pass


def main_for(factory: Callable[[], FingerTapNode], args: list[str] | None = None) -> int:
    """Run one node until SIGINT/SIGTERM (exit 0); bad parameters give one error line and exit 2."""
    stopping = threading.Event()

    def on_signal(signum: int, frame: object) -> None:
        # rclpy's own handler shuts the context down and then calls this one
        stopping.set()
        raise KeyboardInterrupt

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    rclpy.init(args=sys.argv if args is None else args)
    node: FingerTapNode | None = None
    executor = SingleThreadedExecutor()
    try:
        node = factory()
        executor.add_node(node)
        executor.spin()
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok() and not stopping.is_set():
            raise
        # a signal arrived while the executor was taking a message (pybind11 then reports the
        # interrupt as a conversion error) or shut the context down: a normal stop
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
