"""The task-allocation state machine: a pure function of a robot's memory and its observation.

`decide(mem, obs, params) -> (mem, effects)` never touches physics or other robots. The engine
wakes a robot only when something concerns it (arrival, timer, message, low battery, partner in
range, hand-off result) and applies the effects (messages, claims, deposits) in robot-id order.
This module holds the dispatcher and the gathering, deposit, recharge and terminate states; the
relay protocol between gatherers and relayers is relay.py, the energy robots energy.py, the
moves they share moves.py (a handler there asks for the dispatcher by returning redispatch()).
"""

from __future__ import annotations

from swarmlog.sim.controllers.thesis import energy, relay
from swarmlog.sim.controllers.thesis.memory import (  # noqa: F401 - re-exported: the FSM's vocabulary
    Applicant,
    CellQuery,
    Effects,
    FsmParams,
    Mem,
    Obs,
    Point,
    Request,
    dist,
    nearest,
    needed_energy,
    replace,
)
from swarmlog.sim.controllers.thesis.moves import (
    Redispatch,
    dock_tail,
    energy_ok,
    enter,
    go_home,
    go_recharge,
    go_sink,
    run_low,
    step_aside,
)
from swarmlog.sim.controllers.thesis.vocabulary import MOVING_CHECKED, Msg, State
from swarmlog.sim.core.types import Event

IDLE_TOP_UP = 0.5  # a robot with nothing to do recharges first when below this share of E
# the states a decision names most, as module globals (an enum member read off its class: 70 ns)
_DEAD, _DISPATCH, _EXPLORE, _SENSE = State.DEAD, State.DISPATCH, State.EXPLORE, State.SENSE


def dispatch(m: Mem, o: Obs, p: FsmParams, fx: Effects, cause: str, via: State | None = None,
             **changes) -> Mem:
    """Choose the next task, in the dispatcher's priority order (docs/decisions.md, "The
    relay protocol"): battery, full buffer, an open request, a free cell, terminate. `changes`:
    what the handler that asks for it changes in the memory first (made in the same copy);
    `via`: the state m passed through on its way here, unmade (moves.enter)."""
    # the requests still open are kept, the others forgotten (an energy robot keeps its own)
    if m.section < 0:
        changes["heard"], changes["answered"] = relay.still_open(m, o.tick), ()
    if m.state != _DISPATCH:
        m = enter(m, fx, _DISPATCH, cause, via, **changes)
    else:
        m = replace(m, **changes)
    if m.section >= 0:  # an energy robot (Task C) does its own task
        return energy.start_patrol(m, o, p, fx, cause)
    pos = (o.x, o.y)
    held = len(m.buffer)
    free = o.cells.free_count()
    if held >= p.buffer_capacity or (held > 0 and free == 0):
        if not m.relayed:
            si, ds = nearest(p.sinks, pos)
            if p.exchange_dynamic:
                xi, xp = -1, _handoff_point(m, o, p, p.sinks[si])
                dx = dist(pos, xp) if xp is not None else ds
            else:
                xi, dx = nearest(p.xps, pos)
                xp = p.xps[xi]
            if ds >= p.far_threshold and dx < ds and \
                    o.battery >= needed_energy(p, pos, xp, dock_tail(p, xp)):
                return relay.start_recruit(m, o, p, fx, xi, xp if xi < 0 else None)
        return go_sink(m, o, p, fx, "buffer_full" if held >= p.buffer_capacity else "no_cells_left")
    if m.relayed and held > 0:  # relayed data goes to the sink (a collecting relayer, released)
        return go_sink(m, o, p, fx, "relaying")
    if held == 0 and relay.volunteers(m, o, p):
        return relay.start_available(m, o, p, fx, "relay_request_heard")
    cell = o.cells.nearest(o.x, o.y, m.avoid_cell)
    if m.avoid_cell != -1:
        m = replace(m, avoid_cell=-1)
    if cell >= 0:
        c = o.cells.centre(cell)
        tail = dock_tail(p, c)
        if not energy_ok(m, o, p, fx, c, tail):
            return run_low(m, o, p, fx)
        fx.claim = cell
        return enter(m, fx, _EXPLORE, "nearest_cell", goal=c, reach=p.reach, tail=tail,
                     cell=cell)
    # cells claimed but not visited yet (the table does not show this decision's own visit):
    # wait for work, idle
    if o.cells.unvisited() - (fx.visit >= 0) > 0:
        if o.battery < IDLE_TOP_UP * p.capacity:  # time to spare: top up first
            return go_recharge(m, o, p, fx, "idle_top_up")
        return relay.start_available(m, o, p, fx, "no_free_cell")
    return go_home(m, o, p, fx)


def _handoff_point(m: Mem, o: Obs, p: FsmParams, sink: Point) -> Point | None:
    """A dynamic exchange point (task.exchange = dynamic): the centre of the hand-off cell
    nearest the point exchange_fraction of the way from here to the sink, avoiding the points
    of the other open requests this robot has heard; None if no cell qualifies."""
    f = p.exchange_fraction
    x, y = o.x + f * (sink[0] - o.x), o.y + f * (sink[1] - o.y)
    taken = tuple(r.at for r in m.heard if r.at is not None)
    cell = o.cells.handoff_cell(x, y, taken)
    return o.cells.centre(cell) if cell >= 0 else None


def kill(m: Mem, tick: int) -> tuple[Mem, Effects]:
    """The battery is empty: the robot stops for good; what it held is lost."""
    fx = Effects()
    if m.cell >= 0 and m.state == State.EXPLORE:
        fx.release = m.cell
    m = energy.kill_section(m, fx)
    fx.events.append(Event("robot_dead", m.id, (("units_lost", len(m.buffer)),)))
    for colour, cell in m.buffer:
        fx.events.append(Event("data_lost", m.id, (("cell", cell), ("colour", colour))))
    m = enter(m, fx, State.DEAD, "battery_empty", buffer=(), cell=-1, partner=-1)
    return m, fx


def hand_over(giver: Mem, taker: Mem) -> tuple[Mem, Mem, tuple[tuple[int, int], ...]]:
    """The world moves a gatherer's whole buffer to its relayer in one step: (giver, taker,
    the units moved). Data is never in two buffers and never in none."""
    units = giver.buffer
    return replace(giver, buffer=()), replace(taker, buffer=taker.buffer + units), units


def _resolve(m: Mem | Redispatch, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    """A handler's result: its memory, or the dispatcher's choice where it asked for one."""
    if isinstance(m, Redispatch):
        return dispatch(m.mem, o, p, fx, m.cause)
    return m


def decide(m: Mem, o: Obs, p: FsmParams) -> tuple[Mem, Effects]:
    fx = Effects()
    if m.state == _DEAD:
        return m, fx
    if m.state == _DISPATCH:
        return dispatch(m, o, p, fx, "start"), fx
    for msg in o.inbox:
        m = _resolve(_on_message(m, o, p, fx, msg), o, p, fx)
    if fx.transitions:
        return m, fx  # a message changed the task: the rest of obs was about the old goal
    if o.battery_low and m.state in MOVING_CHECKED:
        return _on_battery_low(m, o, p, fx), fx
    handler = _HANDLERS.get(m.state)
    if handler is not None:
        m = _resolve(handler(m, o, p, fx), o, p, fx)
    return m, fx


_ENERGY_MSGS = frozenset({Msg.ENERGY_REQUEST, Msg.ENERGY_OFFER, Msg.ENERGY_ACCEPT, Msg.ENERGY_RELEASE})


def _on_message(m: Mem, o: Obs, p: FsmParams, fx: Effects, msg) -> Mem:
    if msg.type not in _ENERGY_MSGS:
        return relay.on_message(m, o, p, fx, msg)
    if msg.type == Msg.ENERGY_REQUEST:
        return energy.on_request(m, o, p, fx, msg) if m.section >= 0 else m
    if msg.addressee != m.id:
        return m
    return energy.ON_ADDRESSED[msg.type](m, o, p, fx, msg)


def _on_battery_low(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    if m.state == State.TERMINATE and nearest(p.stations, (o.x, o.y))[1] >= p.keepout:
        # nothing left to do: park here rather than spend the rest on the way to a dock
        fx.events.append(Event("parked_low_battery", m.id, (("battery", float(o.battery)),)))
        return replace(m, phase="parked", goal=None)
    if m.section >= 0:
        return energy.on_battery_low(m, o, p, fx)
    if m.state == State.EXPLORE and m.cell >= 0:
        fx.release = m.cell
        m = replace(m, cell=-1)
    return run_low(relay.abandon(m, fx), o, p, fx)


def _explore(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    if o.stuck_giveup:
        fx.release = m.cell
        return dispatch(m, o, p, fx, "stuck", avoid_cell=m.cell, cell=-1)
    if not o.arrived:
        return m
    fx.visit = m.cell
    colour = o.cells.blob_at(m.cell)
    busy = p.sense_ticks if colour >= 0 else 0  # no blob: nothing to look at, 0 s
    if busy == 0 and m.home < 0:
        # nothing to wait for: through sensing and on at once, its memory not made (it would
        # hold no home slot to give back: an exploring robot has given its own, moves.enter)
        fx.transitions.append((m.state, _SENSE, "arrived"))
        return _sensed(m, o, p, fx, colour, _SENSE)
    m = enter(m, fx, _SENSE, "arrived", phase=str(colour), wake=o.tick + busy)
    return _sensed(m, o, p, fx, colour) if busy == 0 else m


def _sense(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    if o.tick < m.wake:
        return m
    return _sensed(m, o, p, fx, int(m.phase))


def _sensed(m: Mem, o: Obs, p: FsmParams, fx: Effects, colour: int,
            via: State | None = None) -> Mem:
    """Sensing done: the unit stored (colour >= 0) and the dispatcher's next task; `via`, as
    dispatch's, when m passed through sensing without a memory of it."""
    cell = m.cell
    if colour >= 0:
        fx.take_blob = cell
        fx.events.append(Event("blob_sensed", m.id, (("cell", cell), ("colour", colour))))
        return dispatch(m, o, p, fx, "sensed", via, cell=-1, buffer=m.buffer + ((colour, cell),))
    return dispatch(m, o, p, fx, "no_blob", via, cell=-1)


def _at_sink(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    if not o.arrived:
        return m
    fx.deposit = m.buffer
    fx.deposit_role = "relayer" if m.relayed else "gatherer"
    return dispatch(m, o, p, fx, "deposited", buffer=(), relayed=False)


def _recharge(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    if m.phase == "" and o.arrived:
        if p.charge_ticks > 0:
            return replace(m, phase="charging", goal=None, wake=o.tick + p.charge_ticks)
        m = replace(m, phase="charging", wake=o.tick)
    if m.phase == "charging" and o.tick >= m.wake:
        fx.recharge = True
        o = replace(o, battery=p.capacity)
        if m.buffer:
            return go_sink(m, o, p, fx, "recharged")
        became = energy.take_section(m, o, p, fx)  # chargers.mode = dynamic
        if became is not None:
            return became
        return dispatch(m, o, p, fx, "recharged")
    return m


def _terminate(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    if m.phase == "parked" and o.make_way is not None:  # step aside, then park again
        return step_aside(m, o, p)
    if m.phase == "aside" and o.arrived:
        return replace(m, phase="", goal=m.slot, reach=p.term_reach)
    if m.phase == "" and o.arrived:
        return replace(m, phase="parked", goal=None)
    if m.phase == "parked" and not m.buffer:
        if o.cells.free_count() > 0 or relay.volunteers(m, o, p):
            return dispatch(m, o, p, fx, "work_appeared")
    return m


_HANDLERS = {
    State.EXPLORE: _explore,
    State.SENSE: _sense,
    State.RECRUIT: relay.recruit,
    State.EXCHANGE: relay.exchange,
    State.TO_EXCHANGE: relay.to_exchange,
    State.AVAILABLE: relay.available,
    State.RELAY: _at_sink,
    State.DEPOSIT: _at_sink,
    State.RECHARGE: _recharge,
    State.TERMINATE: _terminate,
    **energy.HANDLERS,
}
