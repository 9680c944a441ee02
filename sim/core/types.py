"""What a tick puts out, as the recorder observes it: messages, transitions, events, the robots'
arrays; the delivery statuses of a message. (A controller's own codes are its vocabulary,
core/controller.py.)"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from swarmlog.sim.world.messages import (  # noqa: F401 - what a tick puts out
    DELIVERED,
    DROPPED,
    SENT,
    STATUS_NAMES,
    Message,
    MessageRecord,
    lookup,
)

# the event kinds the engine itself writes (a controller's vocabulary adds its own)
ENGINE_EVENTS = ("cell_claimed", "cell_released", "cell_visited", "data_transferred",
                 "handoff_failed", "deposit", "recharge", "stuck", "fault", "run_end",
                 "loss_noticed", "energy_transferred")


# record(cls, values): the named tuple `cls` of these field values, in its fields' order, made
# without its keyword-taking __new__ (a Python-level call: twice the cost); the engine's
# transitions, events and observations and the thesis memory's copies are made so
record = tuple.__new__


class Transition(NamedTuple):
    """One robot's move from one state to another, with its cause. A named tuple, as Event is:
    the engine makes one to three a decision (1.3 a robot-tick at N = 1,000's start), and a
    tuple is one object, made in ~0.18 us where a frozen dataclass took 0.43 by `made` and
    0.56 through __init__."""

    robot: int
    src: int  # state codes of the controller's vocabulary
    dst: int
    cause: str


class Event(NamedTuple):
    """Something that happened, of a kind, to a robot (-1: none), with its data as (key,
    value) pairs. A named tuple (see Transition): a controller makes them with Event(kind,
    robot, data), the engine with `record(Event, (kind, robot, data))`, as its transitions (a
    classmethod that wrapped it cost twice the record itself)."""

    kind: str
    robot: int  # -1 when no robot
    data: tuple[tuple[str, float | int | str], ...] = ()

    def get(self, key: str, default=None):
        return lookup(self.data, key, default)


def made(cls, fields: dict):
    """An instance of the frozen dataclass `cls` whose fields are this dict (every field in it;
    the dict becomes the instance's own, so hand over a fresh one), built without its __init__,
    which sets each field through object.__setattr__ (2-4x the cost; the engine builds a
    tick's output so, and the thesis controller the
    copies of its frozen dataclasses that its `replace` makes: the old record's dict with the
    changes written over it). tests/test_controllers.py holds what the engine and the
    controller make this way to what __init__ makes."""
    obj = object.__new__(cls)
    object.__setattr__(obj, "__dict__", fields)
    return obj


@dataclass(frozen=True)
class TickOutput:
    """Everything that happened in one control step: what a recorder observes."""

    tick: int
    x: np.ndarray  # float32 (N,)
    y: np.ndarray
    theta: np.ndarray
    battery: np.ndarray  # float32
    buffer: np.ndarray  # uint16 units held
    state: np.ndarray  # uint8 state code (the controller's vocabulary)
    transitions: tuple[Transition, ...] = ()
    messages: tuple[MessageRecord, ...] = ()
    events: tuple[Event, ...] = ()

    @classmethod
    def of(cls, **fields) -> TickOutput:
        """A TickOutput with every field given, made as `made` makes it (once a tick: 1.6 us
        through __init__, 0.7 so; a twentieth of a tick at N = 10)."""
        return made(cls, fields)


class Tick:
    """One tick's scratch: the records it emits, in order. A plain class with slots, made once
    a tick (0.84 us as a dataclass with three list factories, 0.27 so)."""

    __slots__ = ("t", "transitions", "messages", "events")

    def __init__(self, t: int) -> None:
        self.t = t
        self.transitions: list[Transition] = []
        self.messages: list[MessageRecord] = []
        self.events: list[Event] = []
