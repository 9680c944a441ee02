"""The thesis controller's moves: entering a state, the battery check (thesis Alg. 6) and the
trips every task ends in (to a dock, to a sink, home, out of a stuck robot's way), shared by the
dispatcher (dispatch.py), the relay protocol (relay.py) and the energy robots (energy.py).

A handler that wants the dispatcher to choose the robot's next task returns `redispatch(mem,
cause)`; the dispatcher, which imports the handlers, carries it out. So imports run one way:
memory <- moves <- relay, energy <- dispatch.
"""

from __future__ import annotations

from typing import NamedTuple

from swarmlog.sim.controllers.thesis.memory import (
    Effects,
    FsmParams,
    Mem,
    Obs,
    Point,
    entered,
    in_station_approach,
    nearest,
    needed_energy,
    replace,
    request_id,
)
from swarmlog.sim.controllers.thesis.vocabulary import Msg, State
from swarmlog.sim.core.types import Event
from swarmlog.sim.kernels.motion import FULL


class Redispatch(NamedTuple):
    """What a handler returns to have the dispatcher choose the next task (with its cause)."""

    mem: Mem
    cause: str


def redispatch(m: Mem, cause: str) -> Redispatch:
    return Redispatch(m, cause)


# a robot keeps its home slot while it waits or parks there (and while it dispatches)
_KEEPS_HOME = frozenset({State.TERMINATE, State.AVAILABLE, State.DISPATCH, State.DEAD})


def dock_tail(p: FsmParams, q: Point) -> float:
    """The distance from q to its nearest dock, the battery check's second leg. Asked of
    fixed points (cells, stations, slots; an energy robot's client is the exception), so each
    answer is kept (p.dock_tails): the nearest-dock scan ran for every cell a robot chose."""
    tail = p.dock_tails.get(q)
    if tail is None:
        tail = p.dock_tails[q] = nearest(p.docks, q)[1]
    return tail


def enter(m: Mem, fx: Effects, state: State, cause: str, via: State | None = None, **kw) -> Mem:
    """Move to `state` (logged with its cause); goal, follow, timer and phase reset unless given.
    A robot leaving its parking place gives its home slot back. `via`: the state the robot
    passed through on its way here in this decision, with no memory made for it (dispatch.py
    _explore), the move logged from it."""
    fx.transitions.append((m.state if via is None else via, state, cause))
    give_back = m.home >= 0 and state not in _KEEPS_HOME
    if give_back:
        fx.home_release = m.home
    return entered(m, state, give_back, kw)


def energy_ok(m: Mem, o: Obs, p: FsmParams, fx: Effects, goal: Point, tail: float) -> bool:
    if o.battery >= needed_energy(p, (o.x, o.y), goal, tail):
        return True
    if o.battery >= p.capacity - FULL:
        # a full battery cannot do better: go anyway rather than recharge forever
        fx.events.append(Event("energy_insufficient", m.id, (("goal_x", goal[0]), ("goal_y", goal[1]))))
        return True
    return False


def go_recharge(m: Mem, o: Obs, p: FsmParams, fx: Effects, cause: str) -> Mem:
    d = p.docks[nearest(p.docks, (o.x, o.y))[0]]
    return enter(m, fx, State.RECHARGE, cause, goal=d, reach=p.area_radius, tail=0.0)


def run_low(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    """Too little energy for the next goal: ask for an energy robot where some serve (Task C)
    and the dock is far (worth_asking), else drive to the dock."""
    if o.chargers_active > 0 and m.section < 0 and worth_asking(p, (o.x, o.y)):
        return ask_for_energy(m, o, p, fx, "battery_low")
    return go_recharge(m, o, p, fx, "battery_low")


def go_sink(m: Mem, o: Obs, p: FsmParams, fx: Effects, cause: str) -> Mem:
    s = p.sinks[nearest(p.sinks, (o.x, o.y))[0]]
    tail = dock_tail(p, s)
    if not energy_ok(m, o, p, fx, s, tail):
        return run_low(m, o, p, fx)
    state = State.RELAY if m.relayed else State.DEPOSIT
    return enter(m, fx, state, cause, goal=s, reach=p.area_radius, tail=tail)


def go_home(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    """Terminate: park at the home slot the shared table gives (its own start slot without one).
    Nothing is left to do, so the battery need only reach the slot, not a dock after it: a
    robot low on energy parks rather than fighting the end-of-run crowd to the dock."""
    if m.home >= 0:  # waiting idle at a home slot: park in it
        home = m.home
    else:
        home = o.home.choose(o.x, o.y) if o.home is not None else -1
    slot = o.home.position(home) if home >= 0 else m.slot
    if not energy_ok(m, o, p, fx, slot, 0.0):
        return go_recharge(m, o, p, fx, "battery_low")
    if home != m.home:
        fx.home_claim = home
    return enter(m, fx, State.TERMINATE, "all_cells_visited", goal=slot, reach=p.term_reach,
                 tail=0.0, slot=slot, home=home)


STEP_ASIDE = 0.6  # m a waiting robot moves out of a stuck robot's way


def step_aside(m: Mem, o: Obs, p: FsmParams) -> Mem:
    """Move STEP_ASIDE away from the stuck robot at o.make_way (phase "aside")."""
    dx, dy = o.x - o.make_way[0], o.y - o.make_way[1]
    n = max((dx * dx + dy * dy) ** 0.5, 1e-9)
    lo, hi = p.area_radius, p.side - p.area_radius
    to = (min(max(o.x + STEP_ASIDE * dx / n, lo), hi), min(max(o.y + STEP_ASIDE * dy / n, lo), hi))
    return replace(m, phase="aside", goal=to, reach=p.reach)


# -- the robot that runs low -------------------------------------------------------------------
ASK_DOCK_DISTANCE = 5.0  # m: nearer a dock than this, driving there beats waiting


def worth_asking(p: FsmParams, pos: tuple[float, float]) -> bool:
    """Waiting for an energy robot pays only away from the dock, and a robot that stops to
    wait must not stand in a station's approach (it walled the docks off at scale)."""
    return nearest(p.docks, pos)[1] >= ASK_DOCK_DISTANCE and not in_station_approach(p, pos)


def ask_for_energy(m: Mem, o: Obs, p: FsmParams, fx: Effects, cause: str) -> Mem:
    """Stop and ask for an energy robot (chargers on); the battery still reaches a dock from
    here (the check that failed counted the goal and a dock after it)."""
    rid = request_id(m)
    need = p.capacity - o.battery
    until = o.tick + p.energy_wait_ticks
    fx.send.append((Msg.ENERGY_REQUEST, -1, (("request", rid), ("x", o.x), ("y", o.y),
                                             ("need", need), ("until", until))))
    return enter(m, fx, State.WAIT_ENERGY, cause, goal=None, request=rid,
                     requests_made=m.requests_made + 1, partner=-1, wake=until)


