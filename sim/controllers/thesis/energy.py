"""Task C, energy robots (the thesis's future work, section 5.3), as FSM handlers.

An energy robot carries a store of energy (`chargers.store` full batteries) and patrols its
section of the arena (`patrol`: back and forth along the section's middle). A robot that runs
low (the Alg. 6 check fails on its way) at least 5 m from a dock and clear of the stations'
approaches stops and broadcasts `energy_request` (where it is, what it needs) and waits
(`wait_energy`) instead of driving to the dock. An energy robot that
hears it, has energy in its store and the battery for the trip, answers `energy_offer`; the
first offer is taken (`energy_accept`); the energy robot drives to it (`serve`), transfers
(`give_energy`, at `chargers.rate`; the world moves the energy and logs `energy_transferred`)
and goes back to patrolling, or to the dock (`refill`) once its store runs below
`chargers.refill_below` of full or its own battery runs low. Either side drops the deal with
`energy_release`. A robot whose wait brings no offer, or whose energy robot does not come in
time, drives to the dock as before.

Who becomes one (`chargers.mode`): "fixed", the last `chargers.count` robots from the start;
"dynamic", a robot that has just recharged at the dock with nothing in its buffer takes a
section nobody serves (the shared section table, like the cell table), as the thesis's roles
are taken from the situation rather than assigned. An energy robot gives its section back when
it terminates (every cell visited) or dies.
"""

from __future__ import annotations

import math

from swarmlog.sim.controllers.thesis.memory import (
    Effects,
    FsmParams,
    Mem,
    Obs,
    dist,
    nearest,
    needed_energy,
    replace,
)
from swarmlog.sim.controllers.thesis.moves import (
    dock_tail,
    energy_ok,
    enter,
    go_home,
    go_recharge,
    go_sink,
    redispatch,
)
from swarmlog.sim.controllers.thesis.vocabulary import Msg, State
from swarmlog.sim.core.types import Event, Message

OFFERING = "offer"  # a patrolling energy robot that has offered to come


def wait_energy(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    if o.charged:
        if m.buffer:
            return go_sink(replace(m, partner=-1), o, p, fx, "charged")
        return redispatch(replace(m, partner=-1), "charged")
    if o.tick >= m.wake:  # no offer, or the energy robot did not come in time: the dock
        if m.partner >= 0:
            fx.send.append((Msg.ENERGY_RELEASE, m.partner, (("request", m.request),)))
        cause = "energy_robot_late" if m.partner >= 0 else "no_energy_robot"
        return go_recharge(replace(m, partner=-1), o, p, fx, cause)
    return m


def _on_offer(m: Mem, o: Obs, p: FsmParams, fx: Effects, msg: Message) -> Mem:
    rid = int(msg.get("request"))
    if m.state == State.WAIT_ENERGY and m.partner < 0 and rid == m.request:
        fx.send.append((Msg.ENERGY_ACCEPT, msg.sender, (("request", rid),)))
        return replace(m, partner=msg.sender, wake=o.tick + p.energy_serve_ticks)
    # a later offer, or one for a request we no longer wait on: the energy robot goes back
    fx.send.append((Msg.ENERGY_RELEASE, msg.sender, (("request", rid),)))
    return m


# -- the energy robot --------------------------------------------------------------------------
def start_refill(m: Mem, o: Obs, p: FsmParams, fx: Effects, cause: str) -> Mem:
    d = p.docks[nearest(p.docks, (o.x, o.y))[0]]
    return enter(m, fx, State.REFILL, cause, goal=d, reach=p.area_radius, tail=0.0,
                     partner=-1)


def start_patrol(m: Mem, o: Obs, p: FsmParams, fx: Effects, cause: str) -> Mem:
    if o.cells.all_visited():  # the swarm's work is done: park, and give the section back
        fx.section_release = m.section
        return go_home(replace(m, section=-1, store=0.0), o, p, fx)
    a, b = p.sections[m.section]
    goal = a if dist((o.x, o.y), a) >= dist((o.x, o.y), b) else b  # the far end first
    if not energy_ok(m, o, p, fx, goal, dock_tail(p, goal)):
        return start_refill(m, o, p, fx, "battery_low")
    return enter(m, fx, State.PATROL, cause, goal=goal, reach=p.reach,
                     tail=dock_tail(p, goal), partner=-1, wake=o.tick + p.idle_ticks)


def patrol(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    if m.phase == OFFERING and o.tick >= m.deadline:  # the offer was not taken
        m = replace(m, phase="", partner=-1)
    if o.arrived or (m.phase == "" and o.tick >= m.wake):
        return start_patrol(m, o, p, fx, "patrol")
    return m


def on_request(m: Mem, o: Obs, p: FsmParams, fx: Effects, msg: Message) -> Mem:
    if m.state != State.PATROL or m.phase == OFFERING:
        return m
    if m.store < p.store_capacity * p.refill_below:
        return m
    at = (float(msg.get("x")), float(msg.get("y")))
    if o.battery < needed_energy(p, (o.x, o.y), at, dock_tail(p, at)):
        return m
    fx.send.append((Msg.ENERGY_OFFER, msg.sender, (("request", int(msg.get("request"))),
                                                   ("dist", dist((o.x, o.y), at)))))
    give = min(float(msg.get("need")), m.store)
    return replace(m, phase=OFFERING, partner=msg.sender, request=int(msg.get("request")),
                   client_at=at, give=give, deadline=o.tick + p.confirm_ticks,
                   wake=o.tick + p.confirm_ticks)


def _on_accept(m: Mem, o: Obs, p: FsmParams, fx: Effects, msg: Message) -> Mem:
    if m.state != State.PATROL or m.phase != OFFERING or msg.sender != m.partner:
        fx.send.append((Msg.ENERGY_RELEASE, msg.sender, (("request", int(msg.get("request"))),)))
        return m
    return enter(m, fx, State.SERVE, "energy_accepted", goal=m.client_at,
                     reach=p.energy_range, tail=dock_tail(p, m.client_at),
                     partner=m.partner, wake=o.tick + p.energy_serve_ticks)


def serve(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    if o.arrived:
        ticks = max(1, math.ceil(m.give / (p.energy_rate * p.dt)))
        return enter(m, fx, State.GIVE_ENERGY, "at_client", goal=None, partner=m.partner,
                         wake=o.tick + ticks)
    if o.tick >= m.wake:
        fx.send.append((Msg.ENERGY_RELEASE, m.partner, (("request", m.request),)))
        return start_patrol(replace(m, partner=-1), o, p, fx, "serve_timeout")
    return m


def give_energy(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    if o.tick < m.wake:
        return m
    fx.give = (m.partner, m.give)
    m = replace(m, store=m.store - m.give, give=0.0, partner=-1)
    if m.store < p.store_capacity * p.refill_below:
        return start_refill(m, o, p, fx, "store_low")
    return start_patrol(m, o, p, fx, "energy_given")


def refill(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    if not o.arrived:
        return m
    fx.recharge = True
    o = replace(o, battery=p.capacity)
    return start_patrol(replace(m, store=p.store_capacity), o, p, fx, "refilled")


def _on_release(m: Mem, o: Obs, p: FsmParams, fx: Effects, msg: Message) -> Mem:
    if msg.sender != m.partner or int(msg.get("request")) != m.request:
        return m
    if m.state == State.PATROL and m.phase == OFFERING:
        return replace(m, phase="", partner=-1, wake=o.tick + p.idle_ticks)
    if m.state == State.SERVE:
        return start_patrol(replace(m, partner=-1), o, p, fx, "released")
    if m.state == State.WAIT_ENERGY:  # the energy robot gave up: wait for another, or the dock
        return replace(m, partner=-1, phase="")
    return m


def on_battery_low(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem:
    """An energy robot's own battery: to the dock (its refill trip), releasing its client."""
    if m.partner >= 0:
        fx.send.append((Msg.ENERGY_RELEASE, m.partner, (("request", m.request),)))
    return start_refill(replace(m, phase=""), o, p, fx, "battery_low")


def kill_section(m: Mem, fx: Effects) -> Mem:
    """A dead energy robot's section is free again (dynamic mode may refill it)."""
    if m.section >= 0:
        fx.section_release = m.section
    return replace(m, section=-1)


def take_section(m: Mem, o: Obs, p: FsmParams, fx: Effects) -> Mem | None:
    """chargers.mode = dynamic: at the dock, recharged and with an empty buffer, take a free
    section and become its energy robot (the store fills here). None: stay what it was."""
    if not p.chargers_dynamic or m.buffer or o.free_section < 0:
        return None
    fx.section_claim = o.free_section
    fx.events.append(Event("energy_robot", m.id, (("section", o.free_section),)))
    m = replace(m, section=o.free_section, store=p.store_capacity)
    return start_patrol(m, o, p, fx, "became_energy_robot")


HANDLERS = {State.PATROL: patrol, State.SERVE: serve, State.GIVE_ENERGY: give_energy,
            State.REFILL: refill, State.WAIT_ENERGY: wait_energy}
ON_ADDRESSED = {Msg.ENERGY_OFFER: _on_offer, Msg.ENERGY_ACCEPT: _on_accept,
                Msg.ENERGY_RELEASE: _on_release}
