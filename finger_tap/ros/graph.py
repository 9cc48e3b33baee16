"""Who published a message: publisher GIDs (from rclpy's MessageInfo) to node names, through the ROS graph.

Discovery may know an endpoint before it knows its node's name (rmw then reports
``_NODE_NAME_UNKNOWN_``): such an answer is not kept, and a lookup of that publisher asks again
once :attr:`PublisherNames.RETRY` has passed.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from rclpy.node import Node

#: What rmw reports for a node whose name discovery has not brought yet.
UNKNOWN = "_NODE_NAME_UNKNOWN_"


def publisher_gid(info: dict) -> bytes:
    """The GID of the publisher that sent a message (b'' if the middleware gave none), from its MessageInfo."""
    return bytes((info.get("publisher_gid") or {}).get("data", b""))


def participant(info: dict) -> bytes:
    """The DDS participant (the process) a message's publisher belongs to: the 12-byte prefix of its GID."""
    return publisher_gid(info)[:12]


def full_name(namespace: str, name: str) -> str:
    """``/ns/name`` of a node."""
    return namespace.rstrip("/") + "/" + name


class PublisherNames:
    """Node names of the publishers of one topic, by GID; the graph is asked again for an unknown GID at most
    every :attr:`RETRY` seconds (a flood from a publisher discovery has not named would otherwise cost a graph
    query per message)."""

    RETRY = 0.2  #: s between graph queries for a GID the graph did not name
    MAX_UNNAMED = 256  #: GIDs remembered as unnamed at most (the oldest are forgotten first)

    def __init__(self, node: Node, topic: str, clock: Callable[[], float] = time.monotonic):
        self._node = node
        self._topic = topic
        self._clock = clock  #: s, monotonic
        self._names: dict[bytes, str] = {}
        self._unnamed: dict[bytes, float] = {}  #: GID -> clock time the graph may be asked again

    def of(self, info: dict) -> str:
        """The full name of the node whose publisher sent the message of ``info`` ('' if the graph has none yet)."""
        key = publisher_gid(info)
        name = self._names.get(key)
        if name is not None:
            return name
        now = self._clock()
        if now < self._unnamed.get(key, -math.inf):
            return ""
        for endpoint in self._node.get_publishers_info_by_topic(self._topic):
            if UNKNOWN not in endpoint.node_name:
                self._names[bytes(endpoint.endpoint_gid)] = full_name(endpoint.node_namespace, endpoint.node_name)
        name = self._names.get(key, "")
        if name:
            self._unnamed.pop(key, None)
        else:
            if len(self._unnamed) >= self.MAX_UNNAMED:
                del self._unnamed[next(iter(self._unnamed))]
            self._unnamed[key] = now + self.RETRY
        return name

    def nodes(self) -> list[str]:
        """Full names of the nodes publishing the topic now."""
        return sorted({full_name(e.node_namespace, e.node_name)
                       for e in self._node.get_publishers_info_by_topic(self._topic)})
