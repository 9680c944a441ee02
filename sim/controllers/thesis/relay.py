"""The relay protocol between a gatherer and its relayer (thesis 3.3.2, 3.4.2), as FSM handlers.

Gatherer: `recruit` (in place: broadcast `relay_request`, collect `available_response`s for the
slot T) -> choose by strategy, `relay_accept` the best applicant and wait `confirm_timeout` for
its `relay_confirm`; on a decline, a withdrawal or silence, accept the next applicant (the
runners-up are still on standby) -> once confirmed, release the rest and drive to the exchange
point (`exchange`) -> `data_transfer`, hand-off.

Relayer: `available` (the thesis's idle state: apply to the oldest open request it can serve,
or with task.answer = every to all of them, and wait) ->
on an accept, confirm it, withdraw its other applications (`relay_withdraw`) and drive to the
exchange point (`to_exchange`) -> receive the data, `relay` it to the sink. Applicants not
chosen stay available until released or until the request's standby ends; a robot with nothing
to do while cells remain unvisited also waits here.

The dispatcher and the other states are dispatch.py's; a handler here that wants the
dispatcher to choose the next task returns `redispatch(mem, cause)` (moves.py).
"""

from __future__ import annotations

from bisect import bisect_left
from operator import attrgetter

from swarmlog.sim.controllers.thesis.memory import (
    Applicant,
    Effects,
    FsmParams,
    Mem,
    Obs,
    Point,
    Request,
    dist,
    exchange_point,
    in_station_approach,
    nearest,
    needed_energy,
    replace,
    request_id,
)
from swarmlog.sim.controllers.thesis.moves import (
    dock_tail,
    energy_ok,
    enter,
    go_sink,
    redispatch,
    step_aside,
)
from swarmlog.sim.controllers.thesis.vocabulary import Msg, State
from swarmlog.sim.core.types import Event, Message

RECRUITING, CONFIRMING = "", "confirm"  # the gatherer's phases in `recruit`
_ID = attrgetter("id")  # a request's id: what `heard` is kept sorted by


# -- what a robot knows of the open requests ---------------------------------------------------
def still_open(m: Mem, tick: int) -> tuple[Request, ...]:
    if not m.heard:  # (most robots have heard none: the dispatcher asks at every decision)
        return ()
    return tuple(r for r in m.heard if r.expires > tick and r.gatherer != m.id)


def _relay_trip(p: FsmParams, r: Request) -> tuple[Point, float]:
    """The exchange point and the rest of a relay trip from it: to its sink, then a dock."""
    xp = r.at if r.at is not None else p.xps[r.xp]
    tail = p.trip_tails.get(xp)
    if tail is None:
        sink = p.sinks[nearest(p.sinks, xp)[0]]
        tail = p.trip_tails[xp] = dist(xp, sink) + dock_tail(p, sink)
    return xp, tail


def room(m: Mem, p: FsmParams) -> int:
    """Units robot m's buffer can still take."""
    return p.buffer_capacity - len(m.buffer)


def _servable(m: Mem, o: Obs, p: FsmParams) -> list[Request]:
    """Requests still recruiting that this robot has the energy and the room to relay for."""
    out = []
    free = room(m, p)
    for r in m.heard:
        if r.closes > o.tick and r.gatherer != m.id and r.units <= free:
            xp, tail = _relay_trip(p, r)
            if o.battery >= needed_energy(p, (o.x, o.y), xp, tail):
                out.append(r)
    return out


def can_serve(m: Mem, o: Obs, p: FsmParams) -> bool:
    return bool(_servable(m, o, p))


def volunteers(m: Mem, o: Obs, p: FsmParams) -> bool:
    """Does robot m take up relaying now? The thesis's rule: whenever it can serve an open
    request. The response-threshold model's (p.thresholds): with probability
    s^2 / (s^2 + theta^2), s the open requests it can serve, theta its threshold."""
    if not m.heard:
        return False
    s = len(_servable(m, o, p))
    return s > 0 and (p.thresholds is None or responds(p, m.id, s, 2 * o.tick))


def responds(p: FsmParams, robot: int, s: int, key: int) -> bool:
    """A response-threshold draw: uniform in [0, 1) from (seed, robot, key), under T(s)."""
    theta = p.thresholds[robot]
    return uniform(p.seed, robot, key) < s * s / (s * s + theta * theta)


def uniform(seed: int, robot: int, key: int) -> float:
    """A deterministic draw in [0, 1) (splitmix64 of the three): the same run, the same draws,
    with no random state in a memory."""
    z = (seed * 0x9E3779B97F4A7C15 + robot * 0xBF58476D1CE4E5B9 + key * 0x94D049BB133111EB) & MASK
    for mul, shift in ((0xBF58476D1CE4E5B9, 30), (0x94D049BB133111EB, 27)):
        z = ((z ^ (z >> shift)) * mul) & MASK
    return ((z ^ (z >> 31)) >> 11) / float(1 << 53)


MASK = (1 << 64) - 1


def _standby(m: Mem, tick: int) -> list[Request]:
    """Requests this robot applied to whose gatherer may still choose it, in id order: each
    answer found by bisection (`heard` is kept sorted by id, `answered` sorted; a set and a
    scan of `heard`, three times a decision, were ~3% of N = 10,000's relaying tick)."""
    heard, out = m.heard, []
    for rid in m.answered:
        k = bisect_left(heard, rid, key=_ID)
        if k < len(heard):
            r = heard[k]
            if r.id == rid and r.expires > tick:
                out.append(r)
    return out


# -- relayer side ------------------------------------------------------------------------------
def _answer(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    """Apply to the open requests this robot can serve: to every one (task.answer = every),
    or (one, the thesis's idle state) to the oldest, and to the next only once that gatherer
    has released it or its standby has ended."""
    answered = set(m.answered)
    before = len(answered)
    servable = _servable(m, o, p)
    stimulus = len(servable)  # the response-threshold model's s: every request it could serve
    if p.answer_one:
        if _standby(m, o.tick):
            return m
        servable = sorted(servable, key=lambda r: (r.closes, r.id))
    for r in servable:
        if r.id not in answered:
            if p.thresholds is not None and not responds(p, m.id, stimulus, 2 * r.id + 1):
                continue  # the response-threshold model: this request did not move it
            payload = (("request", r.id), ("energy", float(o.battery)),
                       ("dist", dist((o.x, o.y), _relay_trip(p, r)[0])))
            if m.buffer:  # a relayer already holding data says how much more it can take
                payload += (("room", room(m, p)),)
            fx.send.append((Msg.AVAILABLE_RESPONSE, r.gatherer, payload))
            answered.add(r.id)
            if p.answer_one:
                break
    if len(answered) == before:  # applied to nothing new: the same memory
        return m
    return replace(m, answered=tuple(sorted(answered)))


def _wait(m: Mem, o: Obs, p: FsmParams) -> Mem:
    """Stay available: wake when the first standby ends, and at least every idle period."""
    wake = min([o.tick + p.idle_ticks, *(r.expires for r in _standby(m, o.tick))])
    return m if wake == m.wake else replace(m, wake=wake)


def start_available(m: Mem, o: Obs, p: FsmParams, fx: Effects, cause: str) -> Mem:
    """Stop and wait (the thesis's idle state); but not in the approach to a sink or dock: a
    robot idle there waits at a home slot instead (where parked robots are out of the way),
    still available."""
    m = enter(m, fx, State.AVAILABLE, cause, answered=())
    if (in_station_approach(p, (o.x, o.y)) or m.home >= 0) and o.home is not None:
        home = m.home if m.home >= 0 else o.home.choose(o.x, o.y)
        if home >= 0:
            slot = o.home.position(home)
            if energy_ok(m, o, p, fx, slot, dock_tail(p, slot)):
                if home != m.home:
                    fx.home_claim = home
                m = replace(m, goal=slot, reach=p.term_reach, tail=dock_tail(p, slot),
                            home=home)
    return _wait(_answer(m, o, p, fx), o, p)


def available(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    """Stay while a gatherer may still choose us or a request can be served; else back to
    work (a free cell), or on to terminate (every cell visited), or go on waiting."""
    heard = still_open(m, o.tick)
    if len(heard) != len(m.heard):  # (a filter of m.heard: the same length, the same requests)
        m = replace(m, heard=heard)
    m = _answer(m, o, p, fx)
    if o.make_way is not None and m.goal is None:  # out of a stuck robot's way
        m = step_aside(m, o, p)
    elif o.arrived and m.phase == "aside" and m.home >= 0:  # back to the home slot it waits at
        m = replace(m, phase="", goal=o.home.position(m.home), reach=p.term_reach)
    elif o.arrived:
        m = replace(m, goal=None, phase="")
    if _standby(m, o.tick):
        return _wait(m, o, p)
    if m.buffer:  # a relayer collecting from several gatherers (task.multi_collect)
        if can_serve(m, o, p):
            return _wait(m, o, p)
        return go_sink(m, o, p, fx, "collected")
    if o.cells.free_count() > 0 or o.cells.all_visited():
        return redispatch(m, "requests_expired" if m.answered else "work_appeared")
    return _wait(m, o, p)


def _on_accept(m: Mem, o: Obs, p: FsmParams, fx: Effects, msg: Message) -> Mem:
    rid = int(msg.get("request"))
    req = next((r for r in _standby(m, o.tick) if r.id == rid), None)
    if m.state != State.AVAILABLE or req is None:
        fx.send.append((Msg.RELAY_DECLINE, msg.sender, (("request", rid),)))
        return m
    fx.send.append((Msg.RELAY_CONFIRM, msg.sender, (("request", rid),)))
    others = [r for r in _standby(m, o.tick) if r.id != rid]
    for r in others:  # committed: the other gatherers must not count on us
        fx.send.append((Msg.RELAY_WITHDRAW, r.gatherer, (("request", r.id),)))
    gone = {rid} | {r.id for r in others}
    if msg.get("xp_x", None) is not None:  # the gatherer tells where the hand-off takes place
        req = replace(req, at=(float(msg.get("xp_x")), float(msg.get("xp_y"))))
    xp, tail = _relay_trip(p, req)
    return enter(m, fx, State.TO_EXCHANGE, "relay_accepted", goal=xp, reach=p.area_radius,
                     tail=tail, follow=msg.sender, partner=msg.sender, xp=req.xp, xp_at=req.at,
                     request=rid,
                     deadline=o.tick + p.rendezvous_ticks, wake=o.tick + p.rendezvous_ticks,
                     heard=tuple(r for r in m.heard if r.id not in gone), answered=())


def to_exchange(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    if o.handoff == "in":  # the world has moved the data into our buffer (fsm.hand_over)
        fx.send.append((Msg.TRANSFER_ACK, m.partner, (("request", m.request),
                                                      ("units", len(o.handoff_units)))))
        m = replace(m, relayed=True, partner=-1)
        if p.multi_collect and room(m, p) > 0 and can_serve(m, o, p):
            return start_available(m, o, p, fx, "collect_more")  # room left: serve another
        return go_sink(m, o, p, fx, "data_received")
    if o.arrived and m.phase == "":  # wait here, but close in on the gatherer when it comes near
        m = replace(m, goal=None)
    if m.phase == "receiving" and o.tick >= m.wake:
        return redispatch(replace(m, partner=-1), "transfer_timeout")
    if o.tick >= m.deadline:
        return redispatch(replace(m, partner=-1), "rendezvous_timeout")
    return m


# -- gatherer side -----------------------------------------------------------------------------
def start_recruit(m: Mem, o: Obs, p: FsmParams, fx: Effects, xi: int,
                  at: Point | None = None) -> Mem:
    """Broadcast a request and open the recruitment slot, here: applicants answer a gatherer
    that stays within their reach (docs/decisions.md, "Recruiting in place"). `at`: the
    hand-off point the gatherer picked (task.exchange = dynamic; xi is then -1)."""
    rid = request_id(m)
    closes = o.tick + p.timeout_ticks
    expires = closes + p.standby_ticks
    payload = (("request", rid), ("xp", xi), ("closes", closes), ("expires", expires))
    if p.multi_collect:
        payload += (("units", len(m.buffer)),)
    if at is not None:
        payload += (("xp_x", at[0]), ("xp_y", at[1]))
        fx.events.append(Event("exchange_point", m.id, (("request", rid), ("x", at[0]),
                                                         ("y", at[1]))))
    fx.send.append((Msg.RELAY_REQUEST, -1, payload))
    return enter(m, fx, State.RECRUIT, "far_and_full", goal=None, xp=xi, xp_at=at, request=rid,
                     requests_made=m.requests_made + 1, applicants=(), partner=-1,
                     deadline=expires, wake=closes, phase=RECRUITING)


def _choose(apps: tuple[Applicant, ...], strategy: int) -> tuple[Applicant, ...]:
    """Applicants best first: max energy (0) or nearest the exchange point (1); ties lowest id."""
    if strategy == 0:
        return tuple(sorted(apps, key=lambda a: (-a.energy, a.robot)))
    return tuple(sorted(apps, key=lambda a: (a.dist, a.robot)))


def _release_all(m: Mem, fx: Effects, robots) -> None:
    for r in robots:
        fx.send.append((Msg.RELAY_RELEASE, r, (("request", m.request),)))


def _next_applicant(m: Mem, o: Obs, p: FsmParams, fx: Effects, cause: str) -> Mem:
    """Accept the best applicant not yet tried, while they are still on standby; else carry
    the data ourselves."""
    if m.applicants and o.tick < m.deadline:
        nxt, rest = m.applicants[0], m.applicants[1:]
        payload = (("request", m.request), ("xp", m.xp))
        if m.xp_at is not None:
            payload += (("xp_x", m.xp_at[0]), ("xp_y", m.xp_at[1]))
        fx.send.append((Msg.RELAY_ACCEPT, nxt.robot, payload))
        return replace(m, phase=CONFIRMING, partner=nxt.robot, applicants=rest,
                       wake=o.tick + p.confirm_ticks)
    _release_all(m, fx, [a.robot for a in m.applicants])
    fx.retire = Msg.RELAY_REQUEST
    return go_sink(replace(m, applicants=(), partner=-1), o, p, fx, cause)


def recruit(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    if m.phase == RECRUITING and o.tick >= m.wake:  # the slot closes
        units = len(m.buffer)  # only a relayer that can carry all of it (thesis 3.3.2)
        short = [a.robot for a in m.applicants if a.room < units]
        if short:
            _release_all(m, fx, short)
        fits = tuple(a for a in m.applicants if a.room >= units)
        m = replace(m, applicants=_choose(fits, p.strategy))
        return _next_applicant(m, o, p, fx, "no_applicant")
    if m.phase == CONFIRMING and o.tick >= m.wake:  # the chosen one never confirmed
        _release_all(m, fx, [m.partner])  # in case it did commit and only its answer was lost
        return _next_applicant(replace(m, partner=-1), o, p, fx, "no_relayer_confirmed")
    return m


def _on_confirm(m: Mem, o: Obs, p: FsmParams, fx: Effects, msg: Message) -> Mem:
    if m.state != State.RECRUIT or m.phase != CONFIRMING or msg.sender != m.partner:
        _release_all(m, fx, [msg.sender])  # a confirmation we no longer wait for
        return m
    _release_all(m, fx, [a.robot for a in m.applicants])
    fx.retire = Msg.RELAY_REQUEST
    xp = exchange_point(p, m)
    return enter(m, fx, State.EXCHANGE, "relayer_confirmed", goal=xp, reach=p.area_radius,
                     tail=dock_tail(p, xp), applicants=(),
                     deadline=o.tick + p.rendezvous_ticks, wake=o.tick + p.rendezvous_ticks)


def exchange(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    if o.handoff == "ok":
        return redispatch(replace(m, buffer=(), partner=-1), "transferred")
    if o.handoff == "failed":  # the partner was not (or no longer) ours
        return go_sink(replace(m, partner=-1), o, p, fx, "handoff_failed")
    if o.arrived:
        m = replace(m, goal=None)
    if m.phase == "" and o.partner_dist <= p.transfer_range:
        fx.send.append((Msg.DATA_TRANSFER, m.partner,
                        (("request", m.request), ("units", len(m.buffer)))))
        return replace(m, phase="transfer", goal=None, wake=o.tick + p.transfer_ticks)
    if m.phase == "transfer" and o.tick >= m.wake:
        fx.handoff = m.partner
        return replace(m, phase="handoff", wake=-1)
    if m.phase == "" and o.tick >= m.deadline:
        _release_all(m, fx, [m.partner])
        return go_sink(replace(m, partner=-1), o, p, fx, "rendezvous_timeout")
    return m


# -- messages ----------------------------------------------------------------------------------
def on_message(m: Mem, o: Obs, p: FsmParams, fx: Effects, msg: Message) -> Mem:
    if msg.type == Msg.RELAY_REQUEST:
        return _on_request(m, o, p, fx, msg)
    if msg.addressee != m.id:
        return m
    handler = _ON_ADDRESSED.get(msg.type)
    return m if handler is None else handler(m, o, p, fx, msg)


def _on_request(m: Mem, o: Obs, p: FsmParams, fx: Effects, msg: Message) -> Mem:
    rid = int(msg.get("request"))
    heard = m.heard
    k = bisect_left(heard, rid, key=_ID)  # where this one goes
    if msg.sender == m.id or (k < len(heard) and heard[k].id == rid):
        return m
    f = dict(msg.payload)  # (one pass over the payload, not one per field)
    at = None
    if f.get("xp_x") is not None:
        at = (float(f["xp_x"]), float(f["xp_y"]))
    req = Request(rid, msg.sender, int(f.get("xp", -1)), int(f.get("closes", -1)),
                  int(f.get("expires", -1)), int(f.get("units", 0)), at)
    m = replace(m, heard=heard[:k] + (req,) + heard[k:])
    if m.state == State.AVAILABLE:
        return _wait(_answer(m, o, p, fx), o, p)
    if m.state == State.TERMINATE and m.phase == "parked" and not m.buffer and volunteers(m, o, p):
        return redispatch(m, "relay_request_heard")
    return m


def _on_response(m: Mem, o: Obs, p: FsmParams, fx: Effects, msg: Message) -> Mem:
    rid = int(msg.get("request"))
    if m.state == State.RECRUIT and rid == m.request and m.phase == RECRUITING:
        app = Applicant(msg.sender, float(msg.get("energy")), float(msg.get("dist")))
        if msg.get("room", None) is not None:  # a relayer already holding data
            app = replace(app, room=int(msg.get("room")))
        rest = tuple(a for a in m.applicants if a.robot != msg.sender)
        return replace(m, applicants=rest + (app,))
    _release_all(replace(m, request=rid), fx, [msg.sender])  # too late: do not keep it waiting
    return m


def _on_decline(m: Mem, o: Obs, p: FsmParams, fx: Effects, msg: Message) -> Mem:
    if m.state == State.RECRUIT and m.phase == CONFIRMING and msg.sender == m.partner:
        return _next_applicant(replace(m, partner=-1), o, p, fx, "relay_declined")
    return m


def _on_withdraw(m: Mem, o: Obs, p: FsmParams, fx: Effects, msg: Message) -> Mem:
    if m.state != State.RECRUIT or int(msg.get("request")) != m.request:
        return m
    m = replace(m, applicants=tuple(a for a in m.applicants if a.robot != msg.sender))
    if m.phase == CONFIRMING and msg.sender == m.partner:
        return _next_applicant(replace(m, partner=-1), o, p, fx, "relayer_withdrew")
    return m


def _on_release(m: Mem, o: Obs, p: FsmParams, fx: Effects, msg: Message) -> Mem:
    rid = int(msg.get("request"))
    m = replace(m, heard=tuple(r for r in m.heard if r.id != rid),
                answered=tuple(a for a in m.answered if a != rid))
    if m.state == State.AVAILABLE:
        return available(m, o, p, fx)
    if m.state == State.TO_EXCHANGE and msg.sender == m.partner and m.phase != "receiving":
        return redispatch(replace(m, partner=-1), "released")
    if m.state == State.EXCHANGE and msg.sender == m.partner and m.phase != "handoff":
        # the relayer gave up (battery): carry the data ourselves
        return go_sink(replace(m, partner=-1), o, p, fx, "relayer_withdrew")
    return m


def _on_transfer(m: Mem, o: Obs, p: FsmParams, fx: Effects, msg: Message) -> Mem:
    if m.state == State.TO_EXCHANGE and msg.sender == m.partner:
        # wait for the hand-off, but not forever: the gatherer may have gone
        return replace(m, phase="receiving", goal=None, follow=-1,
                       wake=o.tick + 2 * p.transfer_ticks + 10)
    return m


_ON_ADDRESSED = {  # TRANSFER_ACK: the hand-off itself is done by the world, the ack is for the log
    Msg.AVAILABLE_RESPONSE: _on_response,
    Msg.RELAY_ACCEPT: _on_accept,
    Msg.RELAY_CONFIRM: _on_confirm,
    Msg.RELAY_DECLINE: _on_decline,
    Msg.RELAY_WITHDRAW: _on_withdraw,
    Msg.RELAY_RELEASE: _on_release,
    Msg.DATA_TRANSFER: _on_transfer,
}


def abandon(m: Mem, fx: Effects) -> Mem:
    """Leave the relay protocol (battery low): whoever counts on us is released."""
    if m.state == State.RECRUIT:
        _release_all(m, fx, [a.robot for a in m.applicants] + ([m.partner] if m.partner >= 0 else []))
        fx.retire = Msg.RELAY_REQUEST
    elif m.state in (State.EXCHANGE, State.TO_EXCHANGE) and m.partner >= 0:
        _release_all(m, fx, [m.partner])
    elif m.state == State.AVAILABLE:
        for r in _standby(m, -1):
            fx.send.append((Msg.RELAY_WITHDRAW, r.gatherer, (("request", r.id),)))
    return replace(m, partner=-1, applicants=(), answered=())
