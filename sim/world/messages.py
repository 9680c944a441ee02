"""A message as the radio carries it, the record of each send and delivery, and their statuses."""

from __future__ import annotations

from dataclasses import dataclass

# message delivery status
SENT, DELIVERED, DROPPED = 0, 1, 2
STATUS_NAMES = ("sent", "delivered", "dropped")


def lookup(pairs: tuple[tuple[str, object], ...], key: str, default):
    """The value of `key` in a tuple of (key, value) pairs (payloads stay hashable tuples)."""
    for k, v in pairs:
        if k == key:
            return v
    return default


@dataclass(frozen=True)
class Message:
    """A protocol message as a robot sends and receives it."""

    id: int
    type: int  # the controller's message type code
    sender: int
    addressee: int  # -1: broadcast
    tick: int  # tick it was sent
    payload: tuple[tuple[str, float | int], ...] = ()

    def get(self, key: str, default: float | int = -1) -> float | int:
        return lookup(self.payload, key, default)


@dataclass(frozen=True)
class MessageRecord:
    msg: Message
    receiver: int  # -1 for the send record
    hop: int
    status: int  # SENT / DELIVERED / DROPPED
