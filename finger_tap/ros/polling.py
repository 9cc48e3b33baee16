"""Taking messages without an executor wake-up per message: the one place rclpy's take is used directly.

rclpy has no public call that takes every waiting message of a subscription; its
``Subscription.handle.take_message`` (the binding the executor itself uses) is called here
and nowhere else. An executor wake-up costs about 100 us in rclpy, more than a message:
one wake-up that drains a burst (:func:`drain`), or a timer that takes what came
(:class:`PolledCallbackGroup`), is what makes 1 kHz streams affordable in Python.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

from rclpy.callback_groups import CallbackGroup
from rclpy.subscription import Subscription

M = TypeVar("M")


def take_waiting(subscription: Subscription, handle: Callable[[Any, dict], None], limit: int | None = None) -> int:
    """Call ``handle(message, info)`` for each message waiting on ``subscription`` (serialized if it is ``raw``),
    in order, at most ``limit`` of them; how many. ``info`` is rclpy's MessageInfo (publisher GID, sequence)."""
    count = 0
    with subscription.handle:
        while limit is None or count < limit:
            taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
            if taken is None:
                break
            handle(taken[0], taken[1])
            count += 1
    return count


def drain(subscription: Subscription, first: M, handle: Callable[[M], None]) -> None:
    """Handle ``first`` and then every message already waiting on ``subscription``, in order."""
    handle(first)
    take_waiting(subscription, lambda message, _info: handle(message))


class PolledCallbackGroup(CallbackGroup):
    """Subscriptions the executor never waits on: their node takes their messages itself (:func:`take_waiting`).

    For streams read at a low rate (a monitor at 10 Hz of 1 kHz samples). Their QoS depth
    must hold everything that arrives between two reads.
    """

    def can_execute(self, entity: object) -> bool:
        return False

    def beginning_execution(self, entity: object) -> bool:
        return False

    def ending_execution(self, entity: object) -> None:
        pass
