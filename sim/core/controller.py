"""The seam between the engine and a controller: what the engine needs from a task-allocation
rule, and what it gives it.

A controller (the thesis's is `swarmlog.sim.controllers.thesis`) is an object with

- `name`, `version` and a `vocabulary` (`Vocabulary`): its states, message types and event
  kinds, and for each state what the engine and the tools need to know of it (does the robot
  move with its battery checked, sense, head for a station or a dock, go home, explore a cell;
  which task it counts as for the metrics and which role the replay shows);
- `params(cfg, world)`: its parameters, from the resolved config;
- `initial(i, slot, params)`: robot i's first memory;
- `decide(mem, obs, params) -> (mem, effects)`: a pure step; `kill(mem, tick)`, when the battery
  is empty; `hand_over(giver, taker) -> (giver, taker, units)` and `takes_handoff(taker, giver)`,
  for the world's one-step move of a buffer from one robot to another;
- `view(mem) -> View`: what the engine's per-robot arrays hold of a memory;
- `persist_until(type, payload, tick, params)`: how long a sent message stays in the swarm.

The engine never looks inside a memory and names no controller's state: it reads the view and
the vocabulary. The vocabulary goes into every recording (its /world message), so the metrics
and the replay read the meaning of the states from the file.
"""

from __future__ import annotations

import functools
import importlib
import math
import os
import sys
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

import numpy as np

from swarmlog import SwarmlogError
from swarmlog.sim.config.models import Point
from swarmlog.sim.core.types import Event, Message


@dataclass(frozen=True)
class StateInfo:
    """One state of a controller, as the engine and the tools see it."""

    name: str
    task: str  # the task its time counts as (metrics): gatherer, relayer, exchange, idle, ...
    role: str  # what the replay labels a robot in it with
    checked: bool = False  # moving with its battery checked every tick (thesis Alg. 6)
    decides: bool = False  # decides at every tick while in it (a dispatcher)
    senses: bool = False  # turns in place and spends sensing energy
    to_station: bool = False  # bound for a sink or dock: served at the edge of its crowd
    recharging: bool = False  # bound for a dock to charge: an escape costs what it came for
    going_home: bool = False  # bound for its parking slot: the terminate fallbacks apply
    exploring: bool = False  # bound for a cell it gives up after enough stuck escapes


FLAGS = ("checked", "decides", "senses", "to_station", "recharging", "going_home", "exploring")


@dataclass(frozen=True)
class Vocabulary:
    """What a controller's codes mean: states (by code), message types, event kinds."""

    states: tuple[StateInfo, ...]
    messages: tuple[str, ...]
    events: tuple[str, ...]

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.states)

    @functools.cached_property
    def masks(self) -> dict[str, np.ndarray]:
        """A boolean array by state code for each flag of StateInfo."""
        return {f: np.array([getattr(s, f) for s in self.states], dtype=bool) for f in FLAGS}


class View(NamedTuple):
    """What the engine's arrays hold of one robot's memory (core/robots.py)."""

    state: int
    goal: Point | None
    reach: float
    tail: float  # m from the goal on to a dock: the battery check's second leg
    wake: int  # tick of its next timer, -1 none
    partner: int
    follow: int  # partner to close in on near a meeting point, -1 none
    want_partner: bool  # waits for its partner to come within transfer range
    parked: bool  # done: parked for good (the run ends when every living robot is)
    waiting: bool  # standing with nothing to do: steps aside for a stuck robot
    units: tuple  # the data units it holds, (colour, cell)
    section: int  # the energy-robot section it serves, -1 none


class CellQuery(Protocol):
    """Read-only view of the shared table of visited / claimed cells and of the blobs."""

    def nearest(self, x: float, y: float, exclude: int = -1) -> int: ...
    def centre(self, cell: int) -> Point: ...
    def free_count(self) -> int: ...
    def all_visited(self) -> bool: ...
    def unvisited(self) -> int: ...
    def blob_at(self, cell: int) -> int: ...
    def handoff_cell(self, x: float, y: float, avoid: tuple[Point, ...]) -> int: ...


class HomeQuery(Protocol):
    """Read-only view of the home slots where robots park (world/cells.py HomeSlots)."""

    def choose(self, x: float, y: float) -> int: ...
    def position(self, slot: int) -> Point: ...


class Obs(NamedTuple):
    """What the world tells a robot when it decides. (A named tuple, as a View is: the engine
    makes one for every robot that decides, as a plain tuple of its fields in this order.)"""

    tick: int
    x: float
    y: float
    battery: float
    cells: CellQuery
    home: HomeQuery | None = None
    arrived: bool = False
    battery_low: bool = False
    inbox: tuple[Message, ...] = ()
    partner_dist: float = math.inf
    handoff: str = ""  # "ok" / "failed" (the giver), "in" (the taker)
    handoff_units: tuple[tuple[int, int], ...] = ()  # with "in": what the world moved to us
    stuck_giveup: bool = False
    make_way: Point | None = None  # parked: step aside for the stuck robot standing here
    charged: bool = False  # an energy robot has topped this robot's battery up
    free_section: int = -1  # a section no energy robot serves
    chargers_active: int = 0  # sections served


@dataclass
class Effects:
    """What the world must do for a decision (applied by the engine in robot-id order)."""

    send: list[tuple[int, int, tuple]] = field(default_factory=list)  # type, addressee, payload
    claim: int = -1
    release: int = -1
    visit: int = -1
    take_blob: int = -1
    deposit: tuple[tuple[int, int], ...] = ()
    deposit_role: str = ""
    recharge: bool = False
    handoff: int = -1  # hand the buffer to this robot (if it still takes it)
    retire: int = -1  # a message type whose persistent broadcasts of this robot stop spreading
    home_claim: int = -1  # take this home slot to park at
    home_release: int = -1  # give this home slot back
    give: tuple[int, float] | None = None  # (robot, energy) to transfer
    section_claim: int = -1  # serve this energy-robot section
    section_release: int = -1
    events: list[Event] = field(default_factory=list)
    transitions: list[tuple[int, int, str]] = field(default_factory=list)  # src, dst, cause


class Controller(Protocol):
    name: str
    version: str
    vocabulary: Vocabulary

    def params(self, cfg, world) -> object: ...
    def initial(self, i: int, slot: Point, params) -> object: ...
    def decide(self, mem, obs: Obs, params) -> tuple[object, Effects]: ...
    def kill(self, mem, tick: int) -> tuple[object, Effects]: ...
    def hand_over(self, giver, taker) -> tuple[object, object, tuple]: ...
    def takes_handoff(self, taker, giver: int) -> bool: ...
    def view(self, mem) -> View: ...
    def persist_until(self, type_: int, payload: tuple, tick: int, params) -> int: ...


# the bundled controllers by name; a user's own is given as "package.module:Class"
BUNDLED = {"thesis": "swarmlog.sim.controllers.thesis:ThesisController",
           "threshold": "swarmlog.sim.controllers.threshold:ThresholdController"}


def load_controller(spec: str) -> Controller:
    """The controller a scenario names: a bundled name, or "package.module:Class" (imported
    now, from wherever Python finds it, the current folder included)."""
    target = BUNDLED.get(spec, spec)
    module, sep, cls = target.partition(":")
    if not sep or not module or not cls:
        raise SwarmlogError(f"controller {spec!r}: not a bundled controller "
                            f"({', '.join(sorted(BUNDLED))}) nor 'package.module:Class'")
    added = spec not in BUNDLED and os.getcwd() not in sys.path
    if added:  # a user's module beside their scenario, as `python -m` would find it
        sys.path.append(os.getcwd())
    try:
        obj = getattr(importlib.import_module(module), cls)
    except (ImportError, AttributeError) as e:
        raise SwarmlogError(f"controller {spec!r}: cannot load it ({type(e).__name__}: {e})") from None
    finally:
        if added:
            sys.path.remove(os.getcwd())
    missing = [m for m in ("name", "version", "vocabulary", "params", "initial", "decide", "kill",
                           "hand_over", "takes_handoff", "view", "persist_until")
               if not hasattr(obj, m)]
    if missing:
        raise SwarmlogError(f"controller {spec!r}: not a controller (no {', '.join(missing)}; "
                            "see docs/controllers.md)")
    try:
        return obj() if isinstance(obj, type) else obj
    except Exception as e:  # noqa: BLE001 - a user's class: whatever it raises is one line
        raise SwarmlogError(f"controller {spec!r}: cannot create it ({type(e).__name__}: {e})") from None
