"""Vocabulary shared by the simulator and the log: states, message types, event kinds, tick output."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np


class State(IntEnum):
    DISPATCH = 0
    EXPLORE = 1
    SENSE = 2
    RECRUIT = 3
    EXCHANGE = 4
    AVAILABLE = 5
    TO_EXCHANGE = 6
    RELAY = 7
    DEPOSIT = 8
    RECHARGE = 9
    TERMINATE = 10
    DEAD = 11
    # Task C, energy robots (future work; sim/energy.py)
    PATROL = 12  # an energy robot patrolling its section
    SERVE = 13  # driving to a robot that asked for energy
    GIVE_ENERGY = 14  # transferring energy to it
    REFILL = 15  # to the dock: its store (and battery) filled
    WAIT_ENERGY = 16  # a robot low on energy waiting for an energy robot


class Msg(IntEnum):
    RELAY_REQUEST = 0
    AVAILABLE_RESPONSE = 1
    RELAY_ACCEPT = 2
    RELAY_RELEASE = 3
    RELAY_DECLINE = 4
    DATA_TRANSFER = 5
    TRANSFER_ACK = 6
    RELAY_CONFIRM = 7  # the chosen relayer acknowledges the accept
    RELAY_WITHDRAW = 8  # an applicant that committed elsewhere withdraws its application
    ENERGY_REQUEST = 9  # a robot low on energy asks for an energy robot (broadcast)
    ENERGY_OFFER = 10  # an energy robot offers to come
    ENERGY_ACCEPT = 11  # the robot takes the offer
    ENERGY_RELEASE = 12  # either side drops the deal


STATE_NAMES = tuple(s.name.lower() for s in State)
MSG_NAMES = tuple(m.name.lower() for m in Msg)

# event kinds written to the events channel
EVENT_KINDS = (
    "cell_claimed", "cell_released", "cell_visited", "blob_sensed", "data_transferred",
    "handoff_failed", "deposit", "recharge", "robot_dead", "data_lost", "stuck",
    "energy_insufficient", "fault", "run_end", "parked_low_battery",
    "exchange_point", "loss_noticed",  # future work: dynamic exchange points, data-loss handling
    "energy_transferred", "energy_robot",  # future work: energy robots
)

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
    type: Msg
    sender: int
    addressee: int  # -1: broadcast
    tick: int  # tick it was sent
    payload: tuple[tuple[str, float | int], ...] = ()

    def get(self, key: str, default: float | int = -1) -> float | int:
        return lookup(self.payload, key, default)


@dataclass(frozen=True)
class Transition:
    robot: int
    src: State
    dst: State
    cause: str


@dataclass(frozen=True)
class MessageRecord:
    msg: Message
    receiver: int  # -1 for the send record
    hop: int
    status: int  # SENT / DELIVERED / DROPPED


@dataclass(frozen=True)
class Event:
    kind: str
    robot: int  # -1 when no robot
    data: tuple[tuple[str, float | int | str], ...] = ()

    def get(self, key: str, default=None):
        return lookup(self.data, key, default)


@dataclass(frozen=True)
class TickOutput:
    """Everything that happened in one control step: what a recorder observes."""

    tick: int
    x: np.ndarray  # float32 (N,)
    y: np.ndarray
    theta: np.ndarray
    battery: np.ndarray  # float32
    buffer: np.ndarray  # uint16 units held
    state: np.ndarray  # uint8 State
    transitions: tuple[Transition, ...] = ()
    messages: tuple[MessageRecord, ...] = ()
    events: tuple[Event, ...] = ()
