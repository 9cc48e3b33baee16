"""What a recording lacks, counted exactly: the DDS publication sequence numbers of every publisher.

Each publisher (DDS writer, by GID) numbers its messages 1, 2, 3, ... (rclpy's MessageInfo
``publication_sequence_number``). A recorder that sees numbers a, then b > a + 1 lacks the b - a - 1
messages between; one whose first number from a publisher is f > 1 lacks the f - 1 that were sent
before it matched (for a latched topic, the ones the publisher no longer kept). A number seen twice
(a latched message delivered again to a new subscription) is a duplicate, not recorded twice.
Messages a publisher sends after the recorder stopped taking are not counted: nothing tells.
"""

from __future__ import annotations

from collections.abc import Hashable
from dataclasses import dataclass


@dataclass
class PublisherSequence:
    """The sequence numbers of one publisher seen so far."""

    first: int
    last: int
    received: int = 1
    gaps: int = 0  #: messages missing between the first and the last seen

    @property
    def before_first(self) -> int:
        """Messages the publisher sent before the first one seen."""
        return self.first - 1


class Completeness:
    """Per topic and publisher, which messages arrived (see the module docstring)."""

    def __init__(self) -> None:
        self.publishers: dict[str, dict[Hashable, PublisherSequence]] = {}
        self.duplicates = 0

    def seen(self, topic: str, publisher: Hashable, sequence: int) -> bool:
        """Count message ``sequence`` of ``publisher`` on ``topic``; False for a duplicate (do not record it).

        A sequence number of 0 (an rmw that does not number messages) is recorded, not counted.
        """
        if sequence <= 0:
            return True
        known = self.publishers.setdefault(topic, {})
        entry = known.get(publisher)
        if entry is None:
            known[publisher] = PublisherSequence(sequence, sequence)
            return True
        if sequence <= entry.last:
            self.duplicates += 1
            return False
        entry.gaps += sequence - entry.last - 1
        entry.last = sequence
        entry.received += 1
        return True

    def missing(self, topic: str) -> int:
        """Messages the publishers of ``topic`` sent (up to the last one seen) that did not arrive."""
        return sum(p.gaps + p.before_first for p in self.publishers.get(topic, {}).values())

    def gaps(self, topic: str) -> int:
        return sum(p.gaps for p in self.publishers.get(topic, {}).values())

    def before_first(self, topic: str) -> int:
        return sum(p.before_first for p in self.publishers.get(topic, {}).values())

    def all_missing(self, topics: list[str]) -> dict[str, int]:
        """{topic: missing} for ``topics``."""
        return {t: self.missing(t) for t in topics}
