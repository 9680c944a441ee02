"""A minimal controller of one's own (docs/controllers.md): every robot gathers alone.

It explores the nearest free cell, senses a blob there, carries its data to the nearest sink
when its buffer is full, recharges at the nearest dock when the engine says its battery is low,
and parks at a home slot once every cell is visited. No relaying, no messages.

    swarmlog record --set controller=examples.greedy:Greedy -o greedy.mcap   # run from the repository
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from swarmlog.sim.core.controller import Effects, StateInfo, View, Vocabulary
from swarmlog.sim.core.types import Event

STATES = (  # name, the task its time counts as, the role the replay shows, what it means
    ("dispatch", "idle", "gatherer", {"decides": True}),
    ("explore", "gatherer", "gatherer", {"checked": True, "exploring": True}),
    ("sense", "gatherer", "gatherer", {"senses": True}),
    ("deposit", "deposition", "gatherer", {"checked": True, "to_station": True}),
    ("recharge", "recharge", "recharge", {"to_station": True, "recharging": True}),
    ("park", "terminate", "done", {"going_home": True}),
    ("dead", "dead", "dead", {}),
)
S = {name: k for k, (name, *_) in enumerate(STATES)}


@dataclass(frozen=True)
class Mem:
    id: int
    slot: tuple
    state: int
    goal: tuple | None
    reach: float
    tail: float = 0.0  # m from the goal on to a dock: the engine's battery check adds it
    wake: int = -1
    cell: int = -1
    colour: int = -1
    avoid: int = -1  # a cell given up (stuck on the way): not the next one again
    buffer: tuple = ()
    parked: bool = False


def nearest(points, x, y):
    return min(points, key=lambda q: (math.hypot(q[0] - x, q[1] - y), q))


class Greedy:
    name, version = "greedy", "1"
    vocabulary = Vocabulary(tuple(StateInfo(n, t, r, **f) for n, t, r, f in STATES), (),
                            ("blob_sensed", "robot_dead", "data_lost"))

    def params(self, cfg, world):
        return {"sinks": [tuple(p) for p in cfg.world.sinks], "docks": [tuple(p) for p in cfg.world.docks],
                "reach": cfg.nav.reach, "area": cfg.world.area_radius, "home": cfg.terminate.reach,
                "buffer": cfg.robots.buffer_capacity, "sense": round(cfg.task.sense_time / cfg.run.dt)}

    def initial(self, i, slot, p):
        return Mem(i, tuple(slot), S["dispatch"], None, p["reach"])

    def decide(self, m, o, p):
        fx, name = Effects(), STATES[m.state][0]
        if name == "dead" or m.parked:
            return m, fx
        if o.battery_low:  # the engine's check: not enough for the goal and a dock after it
            if name == "explore":
                fx.release, m = m.cell, replace(m, cell=-1)  # its cell is free for others again
            return self.go(m, fx, "recharge", nearest(p["docks"], o.x, o.y), p, "battery_low"), fx
        if name == "explore" and o.stuck_giveup:  # the engine gave the cell up for us
            fx.release, m = m.cell, replace(m, cell=-1, avoid=m.cell)
        elif name == "explore" and o.arrived:
            fx.visit, colour = m.cell, o.cells.blob_at(m.cell)
            if colour >= 0:
                m = self.go(m, fx, "sense", None, p, "arrived")
                return replace(m, colour=colour, wake=o.tick + p["sense"]), fx
            m = replace(m, cell=-1)
        elif name == "sense" and o.tick >= m.wake:
            fx.take_blob = m.cell
            fx.events.append(Event("blob_sensed", m.id, (("cell", m.cell), ("colour", m.colour))))
            m = replace(m, buffer=m.buffer + ((m.colour, m.cell),), cell=-1)
        elif name == "deposit" and o.arrived:
            fx.deposit, fx.deposit_role, m = m.buffer, "gatherer", replace(m, buffer=())
        elif name == "recharge" and o.arrived:
            fx.recharge = True
        elif name == "park" and o.arrived:
            return replace(m, parked=True, goal=None), fx
        elif name != "dispatch":
            return m, fx
        return self.dispatch(m, o, p, fx), fx

    def dispatch(self, m, o, p, fx):
        if len(m.buffer) >= p["buffer"] or (m.buffer and o.cells.free_count() == 0):
            return self.go(m, fx, "deposit", nearest(p["sinks"], o.x, o.y), p, "buffer_full")
        cell = o.cells.nearest(o.x, o.y, m.avoid)
        if cell >= 0:
            fx.claim = cell
            m = self.go(m, fx, "explore", o.cells.centre(cell), p, "nearest_cell")
            return replace(m, cell=cell, avoid=-1)
        if not o.cells.all_visited():  # the free cells are others' now: look again each tick
            return self.go(m, fx, "dispatch", None, p, "no_free_cell")
        slot = o.home.choose(o.x, o.y)
        fx.home_claim = slot
        return self.go(m, fx, "park", o.home.position(slot) if slot >= 0 else m.slot, p, "all_visited")

    def go(self, m, fx, state, goal, p, cause):
        if S[state] != m.state:
            fx.transitions.append((m.state, S[state], cause))
        reach = {"deposit": p["area"], "recharge": p["area"], "park": p["home"]}.get(state, p["reach"])
        tail = math.dist(goal, nearest(p["docks"], *goal)) if goal and state != "park" else 0.0
        return replace(m, state=S[state], goal=goal, reach=reach, tail=tail, wake=-1)

    def kill(self, m, tick):
        fx = Effects(transitions=[(m.state, S["dead"], "battery_empty")])
        fx.events += [Event("robot_dead", m.id, (("units_lost", len(m.buffer)),))]
        fx.events += [Event("data_lost", m.id, (("cell", c), ("colour", k))) for k, c in m.buffer]
        return replace(m, state=S["dead"], goal=None, buffer=()), fx

    def hand_over(self, giver, taker):
        return giver, taker, ()  # never asked: this controller hands nothing over

    def takes_handoff(self, taker, giver):
        return False

    def view(self, m):
        return View(state=m.state, goal=m.goal, reach=m.reach, tail=m.tail, wake=m.wake,
                    partner=-1, follow=-1, want_partner=False, parked=m.parked,
                    waiting=m.parked, units=m.buffer, section=-1)

    def persist_until(self, type_, payload, tick, p):
        return -1
