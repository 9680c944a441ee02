"""The task-allocation state machine: a pure function of a robot's memory and its observation.

`decide(mem, obs, params) -> (mem, effects)` never touches physics or other robots. The engine
wakes a robot only when something concerns it (arrival, timer, message, low battery, partner in
range, hand-off result) and applies the effects (messages, claims, deposits) in robot-id order.
"""

from __future__ import annotations

from swarmlog.sim.memory import (  # noqa: F401 - re-exported: the FSM's vocabulary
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
from swarmlog.sim.types import Event, Message, Msg, State


def _dock_tail(p: FsmParams, q: Point) -> float:
    return nearest(p.docks, q)[1]


def _enter(m: Mem, fx: Effects, state: State, cause: str, **kw) -> Mem:
    fx.transitions.append((m.state, state, cause))
    defaults = dict(goal=None, follow=-1, wake=-1, phase="")
    defaults.update(kw)
    return replace(m, state=state, **defaults)


def _energy_ok(m: Mem, o: Obs, p: FsmParams, fx: Effects, goal: Point, tail: float) -> bool:
    if o.battery >= needed_energy(p, (o.x, o.y), goal, tail):
        return True
    if o.battery >= p.capacity - 1e-9:
        # a full battery cannot do better: go anyway rather than recharge forever
        fx.events.append(Event("energy_insufficient", m.id, (("goal_x", goal[0]), ("goal_y", goal[1]))))
        return True
    return False


def _open_requests(m: Mem, tick: int) -> tuple[Request, ...]:
    return tuple(r for r in m.heard if r.expires > tick and r.gatherer != m.id)


def _relay_energy(p: FsmParams, pos: Point, r: Request) -> tuple[Point, float]:
    xp = p.xps[r.xp]
    sink = p.sinks[nearest(p.sinks, xp)[0]]
    return xp, dist(xp, sink) + _dock_tail(p, sink)


def _go_recharge(m: Mem, o: Obs, p: FsmParams, fx: Effects, cause: str) -> Mem:
    d = p.docks[nearest(p.docks, (o.x, o.y))[0]]
    return _enter(m, fx, State.RECHARGE, cause, goal=d, reach=p.area_radius, tail=0.0)


def _go_sink(m: Mem, o: Obs, p: FsmParams, fx: Effects, cause: str) -> Mem:
    s = p.sinks[nearest(p.sinks, (o.x, o.y))[0]]
    if not _energy_ok(m, o, p, fx, s, _dock_tail(p, s)):
        return _go_recharge(m, o, p, fx, "battery_low")
    state = State.RELAY if m.relayed else State.DEPOSIT
    return _enter(m, fx, state, cause, goal=s, reach=p.area_radius, tail=_dock_tail(p, s))


def dispatch(m: Mem, o: Obs, p: FsmParams, fx: Effects, cause: str) -> Mem:
    """Choose the next task, in the priority order of SPEC section 5."""
    if m.state != State.DISPATCH:
        m = _enter(m, fx, State.DISPATCH, cause)
    pos = (o.x, o.y)
    held = len(m.buffer)
    free = o.cells.free_count()
    m = replace(m, heard=_open_requests(m, o.tick))
    if held >= p.buffer_capacity or (held > 0 and free == 0):
        if not m.relayed:
            _, ds = nearest(p.sinks, pos)
            xi, dx = nearest(p.xps, pos)
            xp = p.xps[xi]
            if ds >= p.far_threshold and dx < ds and \
                    o.battery >= needed_energy(p, pos, xp, _dock_tail(p, xp)):
                return _start_recruit(m, o, p, fx, xi)
        return _go_sink(m, o, p, fx, "buffer_full" if held >= p.buffer_capacity else "no_cells_left")
    if held == 0:
        for r in m.heard:
            xp, tail = _relay_energy(p, pos, r)
            if o.battery >= needed_energy(p, pos, xp, tail):
                return _start_available(m, o, p, fx)
    cell = o.cells.nearest(o.x, o.y, m.avoid_cell)
    m = replace(m, avoid_cell=-1)
    if cell >= 0:
        c = o.cells.centre(cell)
        if not _energy_ok(m, o, p, fx, c, _dock_tail(p, c)):
            return _go_recharge(m, o, p, fx, "battery_low")
        fx.claim = cell
        return _enter(m, fx, State.EXPLORE, "nearest_cell", goal=c, reach=p.reach,
                      tail=_dock_tail(p, c), cell=cell)
    if not _energy_ok(m, o, p, fx, m.slot, _dock_tail(p, m.slot)):
        return _go_recharge(m, o, p, fx, "battery_low")
    return _enter(m, fx, State.TERMINATE, "all_cells_taken", goal=m.slot, reach=p.term_reach,
                  tail=_dock_tail(p, m.slot))


def _start_recruit(m: Mem, o: Obs, p: FsmParams, fx: Effects, xi: int) -> Mem:
    rid = m.id * 1_000_000 + m.requests_made
    xp = p.xps[xi]
    fx.send.append((Msg.RELAY_REQUEST, -1, (("request", rid), ("xp", xi))))
    return _enter(m, fx, State.RECRUIT, "far_and_full", goal=xp, reach=p.area_radius,
                  tail=_dock_tail(p, xp), xp=xi, request=rid, requests_made=m.requests_made + 1,
                  applicants=(), partner=-1, wake=o.tick + p.timeout_ticks)


def _answer(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    answered = set(m.answered)
    for r in m.heard:
        if r.id in answered:
            continue
        xp, tail = _relay_energy(p, (o.x, o.y), r)
        if o.battery >= needed_energy(p, (o.x, o.y), xp, tail):
            fx.send.append((Msg.AVAILABLE_RESPONSE, r.gatherer,
                            (("request", r.id), ("energy", float(o.battery)),
                             ("dist", dist((o.x, o.y), xp)))))
            answered.add(r.id)
    return replace(m, answered=tuple(sorted(answered)))


def _next_expiry(m: Mem) -> int:
    return min((r.expires for r in m.heard), default=-1)


def _start_available(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    m = _enter(m, fx, State.AVAILABLE, "relay_request_heard", answered=())
    m = _answer(m, o, p, fx)
    return replace(m, wake=_next_expiry(m))


def _choose(apps: tuple[Applicant, ...], strategy: int) -> tuple[Applicant, ...]:
    """Applicants best first: max energy (0) or nearest the exchange point (1); ties lowest id."""
    if strategy == 0:
        return tuple(sorted(apps, key=lambda a: (-a.energy, a.robot)))
    return tuple(sorted(apps, key=lambda a: (a.dist, a.robot)))


def hand_over(giver: Mem, taker: Mem) -> tuple[Mem, Mem, tuple[tuple[int, int], ...]]:
    """The world moves a gatherer's whole buffer to its relayer in one step: (giver, taker,
    the units moved). Data is never in two buffers and never in none."""
    units = giver.buffer
    return replace(giver, buffer=()), replace(taker, buffer=taker.buffer + units), units


def kill(m: Mem, tick: int) -> tuple[Mem, Effects]:
    """The battery is empty: the robot stops for good; what it held is lost."""
    fx = Effects()
    if m.cell >= 0 and m.state == State.EXPLORE:
        fx.release = m.cell
    fx.events.append(Event("robot_dead", m.id, (("units_lost", len(m.buffer)),)))
    for colour, cell in m.buffer:
        fx.events.append(Event("data_lost", m.id, (("cell", cell), ("colour", colour))))
    m = _enter(m, fx, State.DEAD, "battery_empty", buffer=(), cell=-1, partner=-1)
    return m, fx


def decide(m: Mem, o: Obs, p: FsmParams) -> tuple[Mem, Effects]:
    fx = Effects()
    if m.state == State.DEAD:
        return m, fx
    if m.state == State.DISPATCH:
        return dispatch(m, o, p, fx, "start"), fx
    for msg in o.inbox:
        m = _on_message(m, o, p, fx, msg)
    if fx.transitions:
        return m, fx  # a message changed the task: the rest of obs was about the old goal
    if o.battery_low and m.state in MOVING_CHECKED:
        return _on_battery_low(m, o, p, fx), fx
    handler = _HANDLERS.get(m.state)
    if handler is not None:
        m = handler(m, o, p, fx)
    return m, fx


def _on_message(m: Mem, o: Obs, p: FsmParams, fx: Effects, msg: Message) -> Mem:
    t = msg.type
    if t == Msg.RELAY_REQUEST:
        rid = int(msg.get("request"))
        if msg.sender != m.id and all(r.id != rid for r in m.heard):
            req = Request(rid, msg.sender, int(msg.get("xp")),
                          msg.tick + p.timeout_ticks + p.request_slack_ticks)
            m = replace(m, heard=tuple(sorted(m.heard + (req,), key=lambda r: r.id)))
            if m.state == State.AVAILABLE:
                m = _answer(m, o, p, fx)
                m = replace(m, wake=_next_expiry(m))
            elif m.state == State.TERMINATE and m.phase == "parked" and not m.buffer:
                m = dispatch(m, o, p, fx, "relay_request_heard")
        return m
    if msg.addressee != m.id:
        return m
    rid = int(msg.get("request"))
    if t == Msg.AVAILABLE_RESPONSE:
        if m.state == State.RECRUIT and rid == m.request and m.phase == "":
            app = Applicant(msg.sender, float(msg.get("energy")), float(msg.get("dist")))
            m = replace(m, applicants=m.applicants + (app,))
        return m
    if t == Msg.RELAY_ACCEPT:
        req = next((r for r in m.heard if r.id == rid and r.expires > o.tick), None)
        if req is None and rid in m.answered:
            # released earlier but still idle: a gatherer's second choice may still take us
            req = Request(rid, msg.sender, int(msg.get("xp")), o.tick + 1)
        if m.state == State.AVAILABLE and req is not None:
            xp = p.xps[req.xp]
            sink = p.sinks[nearest(p.sinks, xp)[0]]
            return _enter(m, fx, State.TO_EXCHANGE, "relay_accepted", goal=xp, reach=p.area_radius,
                          tail=dist(xp, sink) + _dock_tail(p, sink), follow=msg.sender,
                          partner=msg.sender, xp=req.xp, request=rid,
                          deadline=o.tick + p.rendezvous_ticks, wake=o.tick + p.rendezvous_ticks,
                          heard=tuple(r for r in m.heard if r.id != rid))
        fx.send.append((Msg.RELAY_DECLINE, msg.sender, (("request", rid),)))
        return m
    if t == Msg.RELAY_RELEASE:
        m = replace(m, heard=tuple(r for r in m.heard if r.id != rid))
        if m.state == State.AVAILABLE:
            if not _open_requests(m, o.tick):
                return dispatch(m, o, p, fx, "released")
            return replace(m, wake=_next_expiry(m))
        if m.state == State.TO_EXCHANGE and msg.sender == m.partner and m.phase != "receiving":
            return dispatch(replace(m, partner=-1), o, p, fx, "released")
        if m.state == State.EXCHANGE and msg.sender == m.partner and m.phase != "handoff":
            # the relayer gave up (battery): carry the data ourselves
            return _go_sink(replace(m, partner=-1), o, p, fx, "relayer_withdrew")
        return m
    if t == Msg.RELAY_DECLINE:
        if m.state == State.EXCHANGE and msg.sender == m.partner and m.phase in ("", "transfer"):
            return _try_next(replace(m, phase="", wake=m.deadline), o, p, fx)
        return m
    if t == Msg.DATA_TRANSFER:
        if m.state == State.TO_EXCHANGE and msg.sender == m.partner:
            # wait for the hand-off, but not forever: the gatherer may have gone
            return replace(m, phase="receiving", goal=None, follow=-1,
                           wake=o.tick + 2 * p.transfer_ticks + 10)
        return m
    return m  # TRANSFER_ACK: the hand-off itself is done by the world, the ack is for the log


def _try_next(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    if m.applicants:
        nxt, rest = m.applicants[0], m.applicants[1:]
        fx.send.append((Msg.RELAY_ACCEPT, nxt.robot, (("request", m.request), ("xp", m.xp))))
        return replace(m, partner=nxt.robot, applicants=rest)
    return _go_sink(replace(m, partner=-1), o, p, fx, "relay_declined")


def _on_battery_low(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    if m.state == State.EXPLORE and m.cell >= 0:
        fx.release = m.cell
        m = replace(m, cell=-1)
    if m.state in (State.EXCHANGE, State.TO_EXCHANGE) and m.partner >= 0:
        fx.send.append((Msg.RELAY_RELEASE, m.partner, (("request", m.request),)))
    if m.state == State.RECRUIT:
        for a in m.applicants:
            fx.send.append((Msg.RELAY_RELEASE, a.robot, (("request", m.request),)))
    return _go_recharge(replace(m, partner=-1, applicants=()), o, p, fx, "battery_low")


def _explore(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    if o.stuck_giveup:
        fx.release = m.cell
        return dispatch(replace(m, avoid_cell=m.cell, cell=-1), o, p, fx, "stuck")
    if not o.arrived:
        return m
    fx.visit = m.cell
    colour = o.cells.blob_at(m.cell)
    busy = p.sense_ticks if colour >= 0 else 0  # no blob: nothing to look at, 0 s
    m = _enter(m, fx, State.SENSE, "arrived", phase=str(colour), wake=o.tick + busy)
    if busy == 0:
        return _sense(m, o, p, fx)
    return m


def _sense(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    if o.tick < m.wake:
        return m
    colour = int(m.phase)
    cell = m.cell
    m = replace(m, cell=-1)
    if colour >= 0:
        fx.take_blob = cell
        m = replace(m, buffer=m.buffer + ((colour, cell),))
        fx.events.append(Event("blob_sensed", m.id, (("cell", cell), ("colour", colour))))
        return dispatch(m, o, p, fx, "sensed")
    return dispatch(m, o, p, fx, "no_blob")


def _recruit(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    if o.arrived:
        m = replace(m, goal=None)  # wait at the exchange point for the slot to close
    if o.tick < m.wake:
        return m
    ranked = _choose(m.applicants, p.strategy)
    if not ranked:
        return _go_sink(m, o, p, fx, "no_applicant")
    chosen, rest = ranked[0], ranked[1:]
    fx.send.append((Msg.RELAY_ACCEPT, chosen.robot, (("request", m.request), ("xp", m.xp))))
    for a in rest:
        fx.send.append((Msg.RELAY_RELEASE, a.robot, (("request", m.request),)))
    xp = p.xps[m.xp]
    goal = None if m.goal is None else xp
    return _enter(m, fx, State.EXCHANGE, "relayer_chosen", goal=goal, reach=p.area_radius,
                  partner=chosen.robot, applicants=rest,
                  deadline=o.tick + p.rendezvous_ticks, wake=o.tick + p.rendezvous_ticks)


def _exchange(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    if o.handoff == "ok":
        return dispatch(replace(m, buffer=(), partner=-1, applicants=()), o, p, fx, "transferred")
    if o.handoff == "failed":  # the partner was not (or no longer) ours: as a decline
        return _try_next(replace(m, phase="", wake=m.deadline), o, p, fx)
    if o.arrived:
        m = replace(m, goal=None)
    if m.phase == "" and o.partner_dist <= p.transfer_range:
        fx.send.append((Msg.DATA_TRANSFER, m.partner,
                        (("request", m.request), ("units", len(m.buffer)))))
        t = o.tick + p.transfer_ticks
        return replace(m, phase="transfer", goal=None, wake=t)
    if m.phase == "transfer" and o.tick >= m.wake:
        fx.handoff = m.partner
        return replace(m, phase="handoff", wake=-1)
    if m.phase == "" and o.tick >= m.deadline:
        fx.send.append((Msg.RELAY_RELEASE, m.partner, (("request", m.request),)))
        return _go_sink(replace(m, partner=-1, applicants=()), o, p, fx, "rendezvous_timeout")
    return m


def _to_exchange(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    if o.handoff == "in":  # the world has moved the data into our buffer (fsm.hand_over)
        fx.send.append((Msg.TRANSFER_ACK, m.partner, (("request", m.request),
                                                      ("units", len(o.handoff_units)))))
        m = replace(m, relayed=True, partner=-1)
        return _go_sink(m, o, p, fx, "data_received")
    if o.arrived and m.phase == "":
        m = replace(m, goal=None, follow=-1)
    if m.phase == "receiving" and o.tick >= m.wake:
        return dispatch(replace(m, partner=-1), o, p, fx, "transfer_timeout")
    if o.tick >= m.deadline:
        return dispatch(replace(m, partner=-1), o, p, fx, "rendezvous_timeout")
    return m


def _available(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    if not _open_requests(m, o.tick):
        return dispatch(m, o, p, fx, "requests_expired")
    return replace(m, heard=_open_requests(m, o.tick), wake=_next_expiry(m))


def _at_sink(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    if not o.arrived:
        return m
    fx.deposit = m.buffer
    fx.deposit_role = "relayer" if m.relayed else "gatherer"
    return dispatch(replace(m, buffer=(), relayed=False), o, p, fx, "deposited")


def _recharge(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    if m.phase == "" and o.arrived:
        if p.charge_ticks > 0:
            return replace(m, phase="charging", goal=None, wake=o.tick + p.charge_ticks)
        m = replace(m, phase="charging", wake=o.tick)
    if m.phase == "charging" and o.tick >= m.wake:
        fx.recharge = True
        o = replace(o, battery=p.capacity)
        if m.buffer:
            return _go_sink(m, o, p, fx, "recharged")
        return dispatch(m, o, p, fx, "recharged")
    return m


def _terminate(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    if m.phase == "" and o.arrived:
        return replace(m, phase="parked", goal=None)
    if m.phase == "parked" and not m.buffer:
        if o.cells.free_count() > 0 or _open_requests(m, o.tick):
            return dispatch(m, o, p, fx, "work_appeared")
    return m


_HANDLERS = {
    State.EXPLORE: _explore,
    State.SENSE: _sense,
    State.RECRUIT: _recruit,
    State.EXCHANGE: _exchange,
    State.TO_EXCHANGE: _to_exchange,
    State.AVAILABLE: _available,
    State.RELAY: _at_sink,
    State.DEPOSIT: _at_sink,
    State.RECHARGE: _recharge,
    State.TERMINATE: _terminate,
}

# states in which the battery is checked every tick while the robot moves (not recharge itself)
MOVING_CHECKED = frozenset({State.EXPLORE, State.RECRUIT, State.EXCHANGE, State.TO_EXCHANGE,
                            State.RELAY, State.DEPOSIT, State.TERMINATE})
