"""What the task-allocation FSM reads and writes: parameters, a robot's memory, its observation,
the effects of a decision, and the geometry helpers the decisions use."""

from __future__ import annotations

import functools
import math
import types
from dataclasses import dataclass, fields
from dataclasses import replace as _dc_replace
from typing import NamedTuple

import numpy as np

from swarmlog.numba_setup import bind
from swarmlog.sim.config.models import Point
from swarmlog.sim.controllers.thesis.vocabulary import State
from swarmlog.sim.core.controller import CellQuery, Effects, HomeQuery, Obs  # noqa: F401 - the FSM's vocabulary
from swarmlog.sim.core.types import made, record
from swarmlog.sim.kernels import search
from swarmlog.sim.world.arena import STATION_CLEARANCE


@dataclass(frozen=True)
class FsmParams:
    """The thesis controller's parameters, every one from the resolved config (params.py
    fsm_params): no copy of thesis.toml's numbers here."""

    capacity: float  # full battery E
    lam: float
    margin: float
    reserve: float
    buffer_capacity: int
    sinks: tuple[Point, ...]
    docks: tuple[Point, ...]
    xps: tuple[Point, ...]
    strategy: int  # 0 max energy, 1 nearest to the exchange point
    far_threshold: float
    area_radius: float
    reach: float
    term_reach: float
    side: float  # arena side (m)
    keepout: float  # m from a sink or dock inside which nobody parks
    timeout_ticks: int
    sense_ticks: int
    transfer_ticks: int
    transfer_range: float
    rendezvous_ticks: int
    confirm_ticks: int  # a chosen relayer's confirmation must arrive within this
    standby_ticks: int  # after the slot closes, how long applicants wait to be chosen
    idle_ticks: int  # an idle robot with nothing to do looks again this often
    charge_ticks: int
    # the thesis's future work (section 5.3), each off in the thesis default
    multi_collect: bool  # a relayer may collect from several gatherers if its room allows
    answer_one: bool  # an available robot applies to one open request at a time (task.answer)
    exchange_dynamic: bool  # the gatherer picks the hand-off point (task.exchange)
    exchange_fraction: float  # of the way from the gatherer to its sink
    chargers: int  # energy robots (Task C, sim/energy.py): sections of the arena
    chargers_dynamic: bool  # a recharged robot takes a free section (else fixed robots)
    sections: tuple[tuple[Point, Point], ...]  # each section's patrol waypoints
    store_capacity: float  # an energy robot's store, in energy units
    refill_below: float  # share of the store under which it refills at the dock
    energy_rate: float  # energy units per second transferred
    energy_range: float  # m from the robot it charges
    energy_wait_ticks: int  # a robot low on energy waits this long for an offer
    energy_serve_ticks: int  # an accepted energy robot must arrive within this
    dt: float
    robots: int  # the swarm's size (fixed energy robots are its last chargers robots)
    persist: bool  # relay-protocol messages stay in the swarm (comm.persist)
    seed: int  # the run's seed (the response-threshold controller's draws)
    thresholds: tuple[float, ...] | None  # per robot: the response-threshold model's; None: the thesis

    @functools.cached_property
    def stations(self) -> tuple[Point, ...]:
        """Sinks, then docks: the places nobody parks or waits in the way of."""
        return Points(self.sinks + self.docks)

    @functools.cached_property
    def dock_tails(self) -> dict[Point, float]:
        """The distance from each point asked about (a cell's centre, a sink, an exchange
        point, a home slot: fixed points) to its nearest dock (moves.py dock_tail), once each."""
        return {}

    @functools.cached_property
    def trip_tails(self) -> dict[Point, float]:
        """The rest of a relay trip from each exchange point asked about (to its nearest sink,
        then that sink's nearest dock; relay.py): fixed points, so computed once each."""
        return {}


@dataclass(frozen=True)
class Request:
    """A relay request as a robot heard it."""

    id: int
    gatherer: int
    xp: int
    closes: int  # tick its recruitment slot closes: volunteers apply before it
    expires: int  # tick after which its applicants stop waiting to be chosen
    units: int = 0  # the gatherer's units (sent with task.multi_collect: a relayer needs the room)
    at: Point | None = None  # the hand-off point the gatherer picked (task.exchange = dynamic)


@dataclass(frozen=True)
class Applicant:
    robot: int
    energy: float
    dist: float
    room: int = 1 << 30  # units it can still take (sent only by a relayer already holding data)


class Mem(NamedTuple):
    """A robot's own memory. Everything the FSM knows between ticks.

    A named tuple rather than a frozen dataclass: the FSM makes two or three new memories a
    decision, each a copy of the old one with a few fields changed (`replace`), and a tuple is
    one object to allocate and collect where a dataclass is two (the instance and its dict),
    and its fields read a fifth faster (docs/decisions.md "Speed": the scaled N = 200 window
    ran 5-8% faster so). Immutable and hashable as before."""

    id: int
    slot: Point  # its home slot (the start slot, then the one it parks at)
    reach: float  # m: its goal counts as reached this close (nav.reach until a task sets it)
    state: State = State.DISPATCH
    home: int = -1  # the home slot it has taken to park at, -1 none
    goal: Point | None = None
    tail: float = 0.0  # distance from the goal on to a dock, for the battery check
    follow: int = -1  # partner to close in on near the exchange point
    wake: int = -1
    cell: int = -1
    avoid_cell: int = -1
    buffer: tuple[tuple[int, int], ...] = ()  # (colour, cell)
    relayed: bool = False  # holds data received from a gatherer
    phase: str = ""
    deadline: int = -1
    xp: int = -1
    xp_at: Point | None = None  # a dynamic hand-off point (task.exchange = dynamic), else None
    request: int = -1
    requests_made: int = 0
    applicants: tuple[Applicant, ...] = ()  # a recruiting gatherer's applicants not yet tried
    partner: int = -1
    heard: tuple[Request, ...] = ()  # relay requests heard and still open
    answered: tuple[int, ...] = ()  # ids of the requests this robot applied to
    section: int = -1  # an energy robot's section (Task C), -1: not one
    store: float = 0.0  # an energy robot's stored energy
    give: float = 0.0  # energy it has offered to its client
    client_at: Point | None = None  # where that client waits


_MEM_INDEX = {f: i for i, f in enumerate(Mem._fields)}
_STATE, _GOAL, _FOLLOW, _WAKE, _PHASE, _HOME = (_MEM_INDEX[f] for f in (
    "state", "goal", "follow", "wake", "phase", "home"))


def replace(obj, **changes):
    """dataclasses.replace for the FSM's records (its memory, a named tuple, and its frozen
    dataclasses) without re-running __init__: the FSM makes a few new memories per decision,
    and the generic replace was a fifth of a tick. A copy of the old record's fields with the
    changes written over it (a memory's as a list made a tuple, a dataclass's as its dict,
    types.made); a field the record lacks is a TypeError. Another named tuple (an
    observation) is copied by its own _replace (an unknown field: ValueError)."""
    if not changes:
        return obj
    cls = type(obj)
    if cls is Mem:
        vals = list(obj)
        _write(vals, changes)
        return record(Mem, vals)
    if isinstance(obj, tuple):  # another named tuple (an observation)
        return obj._replace(**changes)
    if not changes.keys() <= _field_names(cls):
        return _dc_replace(obj, **changes)  # let dataclasses raise its usual error
    fields_ = obj.__dict__.copy()
    fields_.update(changes)
    return made(cls, fields_)


def entered(m: Mem, state: State, give_home_back: bool, changes: dict) -> Mem:
    """The memory a move to `state` leaves (moves.py enter): goal, follow, timer and phase
    reset (and the home slot, when it is given back), then `changes` written over them; one
    copy, the resets written by index (a dict of them merged with the changes was a quarter of
    enter's cost, and enter runs two or three times a decision)."""
    vals = list(m)
    vals[_STATE], vals[_GOAL], vals[_FOLLOW], vals[_WAKE], vals[_PHASE] = state, None, -1, -1, ""
    if give_home_back:
        vals[_HOME] = -1
    _write(vals, changes)
    return record(Mem, vals)


def _write(vals: list, changes: dict) -> None:
    """Write `changes` into a memory's field values (a list in Mem's field order)."""
    index = _MEM_INDEX
    try:
        for k, v in changes.items():
            vals[index[k]] = v
    except KeyError as e:
        raise TypeError(f"Mem has no field {e.args[0]!r}") from None


@functools.cache
def _field_names(cls) -> frozenset[str]:
    return frozenset(f.name for f in fields(cls))


def request_id(m: Mem) -> int:
    """The id of robot m's next request (relay or energy): unique in the run, its robot's in it."""
    return m.id * REQUESTS_PER_ROBOT + m.requests_made


REQUESTS_PER_ROBOT = 1_000_000


def dist(a: Point, b: Point) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


_MANY = 16  # points: above this many in a plain tuple, `nearest` is one compiled scan


class Points(tuple):
    """A fixed set of points (a world's sinks, docks, exchange points), a tuple that keeps its
    own (k, 2) array for the compiled scan in `nearest`."""

    @functools.cached_property
    def xy(self) -> np.ndarray:
        return np.asarray(self, dtype=np.float64).reshape(-1, 2)


_bound = types.SimpleNamespace(nearest=None)  # nearest_point's code, bound at its first call


def nearest(points: tuple[Point, ...], p: Point) -> tuple[int, float]:
    """Index of the nearest point (ties: lowest index) and its distance. Over a world's fixed
    points (a Points of two or more: its sinks, docks, exchange points, stations) one compiled
    scan (search.nearest_point) finds it, with the same distances to the bit (CPython's
    hypot, compiled: kernels/exact.py): bound, the call costs 0.26 us whatever the count, and
    the loop below 0.35 us for two points, 1.1 for nine (a tiled world's sinks or docks at
    N = 200). A plain tuple goes compiled only above _MANY points (its array made each call)."""
    fixed = isinstance(points, Points)
    if len(points) > (1 if fixed else _MANY):
        xy = points.xy if fixed else np.asarray(points, dtype=np.float64)
        a = (xy, float(p[0]), float(p[1]))
        return (_bound.nearest or bind(_bound, "nearest", search.nearest_point, a))(*a)
    best, bd = 0, math.inf
    for i in range(len(points)):
        d = dist(p, points[i])
        if d < bd:
            best, bd = i, d
    return best, bd


def exchange_point(p: FsmParams, m: Mem) -> Point:
    """Where robot m's hand-off takes place: its dynamic point, else the fixed grid m.xp."""
    return m.xp_at if m.xp_at is not None else p.xps[m.xp]


def in_station_approach(p: FsmParams, pos: Point) -> bool:
    """Within STATION_CLEARANCE of a sink or dock: no place to stop and wait (idle, waiting
    for energy) nor to hand data over."""
    return nearest(p.stations, pos)[1] < STATION_CLEARANCE


def needed_energy(p: FsmParams, pos: Point, goal: Point, tail: float) -> float:
    """Thesis Alg. 6 with margin: energy to reach the goal and then a dock, plus a reserve."""
    return p.lam * (dist(pos, goal) + tail) * (1.0 + p.margin) + p.reserve
