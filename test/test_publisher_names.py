"""Publisher GIDs to node names: the graph asked once per named publisher, and at a bounded rate for others."""

from __future__ import annotations

from dataclasses import dataclass

from finger_tap.ros.graph import UNKNOWN, PublisherNames


@dataclass
class Endpoint:
    endpoint_gid: bytes
    node_name: str
    node_namespace: str = "/"


class Graph:
    """What a node's ``get_publishers_info_by_topic`` answers, and how often it was asked."""

    def __init__(self):
        self.endpoints: list[Endpoint] = []
        self.queries = 0

    def get_publishers_info_by_topic(self, topic: str) -> list[Endpoint]:
        self.queries += 1
        return list(self.endpoints)


def info(gid: bytes) -> dict:
    return {"publisher_gid": {"data": gid}}


def test_a_named_publisher_is_asked_for_once_and_an_unnamed_one_at_most_every_retry():
    graph, now = Graph(), [0.0]
    names = PublisherNames(graph, "muscle_excitation", clock=lambda: now[0])
    graph.endpoints = [Endpoint(b"gen", "excitation_generator"), Endpoint(b"new", UNKNOWN)]
    assert names.of(info(b"gen")) == "/excitation_generator" and graph.queries == 1
    for _ in range(1000):  # a 5 kHz flood from a publisher discovery has not named: 0.2 s of it
        assert names.of(info(b"new")) == ""
        assert names.of(info(b"gen")) == "/excitation_generator"
    assert graph.queries == 2
    graph.endpoints[1] = Endpoint(b"new", "hostile", "/test")  # discovery brings the name
    assert names.of(info(b"new")) == "" and graph.queries == 2  # not asked again before RETRY
    now[0] += PublisherNames.RETRY
    assert names.of(info(b"new")) == "/test/hostile" and graph.queries == 3
    assert names.of(info(b"new")) == "/test/hostile" and graph.queries == 3


def test_the_unnamed_publishers_remembered_are_bounded():
    graph = Graph()
    names = PublisherNames(graph, "muscle_excitation", clock=lambda: 0.0)
    for k in range(5 * PublisherNames.MAX_UNNAMED):
        names.of(info(k.to_bytes(4, "little")))
    assert len(names._unnamed) == PublisherNames.MAX_UNNAMED
