"""The world's side of a decision: a controller's effects carried out, in robot-id order.

`Applying` is the part of the engine (core/engine.py `Simulation`) that changes the world for a
robot: its transitions and events logged, cells claimed, visited and emptied, units deposited,
batteries recharged or topped up, messages sent, home slots and energy sections taken and
given back, a buffer handed over; then its memory stored and its arrays derived from it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from swarmlog.sim.core.controller import Effects
from swarmlog.sim.core.types import Event, Transition, record


class Deposit(NamedTuple):
    """One unit uploaded to the shared server at a sink."""

    cell: int
    colour: int
    robot: int
    role: str  # gatherer / relayer
    tick: int


@dataclass
class Notes:
    """What the world tells a robot at its next decision (set in one tick, read when it next
    decides, which may be the next tick)."""

    arrived: bool = False  # the progress monitor counts its goal as reached
    giveup: bool = False  # give up the cell it is exploring
    handoff: str = ""  # "ok" / "failed" (the giver), "in" (the taker)
    handoff_units: tuple[tuple[int, int], ...] = ()
    make_way: tuple[float, float] | None = None  # parked: a stuck robot next to it is here
    charged: bool = False  # an energy robot has topped its battery up

    def told(self) -> tuple:
        """The observation's fields these notes give, in Obs's order (handoff to charged; its
        `arrived` the wake scan's joins)."""
        return (self.handoff, self.handoff_units, self.giveup, self.make_way, self.charged)


class Applying:
    """The engine's effect handlers (mixed into Simulation, whose state they change)."""

    def _note(self, i: int) -> Notes:
        note = self.notes.get(i)
        if note is None:
            note = self.notes[i] = Notes()
        return note

    def _apply(self, i: int, mem, fx: Effects, pos: np.ndarray, tk) -> None:
        """Carry out robot i's effects on the world, in order, then commit its memory."""
        t = tk.t
        for src, dst, cause in fx.transitions:
            tk.transitions.append(record(Transition, (i, src, dst, cause)))
        self._cell_effects(i, fx, tk)
        tk.events.extend(fx.events)
        if fx.deposit:
            role = fx.deposit_role
            for colour, cell in fx.deposit:
                self.deposited.append(Deposit(cell, colour, i, role, t))
            self.counters.deposits_by_robot[i, 0 if role == "gatherer" else 1] += len(fx.deposit)
            tk.events.append(Event("deposit", i, (("role", role), ("units", len(fx.deposit)),
                                                  ("cells", ",".join(str(c) for _, c in fx.deposit)))))
        if fx.recharge:
            tk.events.append(Event("recharge", i, (("battery_before", float(self.battery[i])),)))
            self.battery[i] = self.capacity
            self.counters.recharges[i] += 1
        if fx.retire >= 0:
            self.radio.retire(i, fx.retire)
        if fx.section_release >= 0:
            self.section_of[fx.section_release] = -1
        if fx.section_claim >= 0:
            self.section_of[fx.section_claim] = i
        if fx.give is not None:
            self._give_energy(i, *fx.give, pos, tk)
        for type_, addressee, payload in fx.send:
            until = self.controller.persist_until(type_, payload, t, self.params) if self.persist else -1
            tk.messages.append(self.radio.send(type_, i, addressee, t, payload,
                                               transmit=bool(self.can_hear[i]), until=until))
            self.counters.messages_sent += 1
        self._commit(i, mem)
        if fx.handoff >= 0:
            self._hand_over(i, fx.handoff, pos, tk)

    def _give_energy(self, i: int, client: int, amount: float, pos: np.ndarray, tk) -> None:
        """Energy robot i tops client's battery up (no more than fits); both hear of it."""
        if not self.alive[client]:
            return
        moved = float(min(amount, self.capacity - self.battery[client]))
        self.battery[client] += moved
        self.counters.energy_given += moved
        tk.events.append(Event("energy_transferred", i, (
            ("to", client), ("energy", moved), ("x", float(pos[i, 0])), ("y", float(pos[i, 1])),
            ("to_x", float(pos[client, 0])), ("to_y", float(pos[client, 1])))))
        self._note(client).charged = True

    def _cell_effects(self, i: int, fx: Effects, tk) -> None:
        cells = self.cells
        if fx.release >= 0:
            cells.release(fx.release)
            tk.events.append(record(Event, ("cell_released", i, (("cell", fx.release),))))
        if fx.claim >= 0:
            cells.claim(fx.claim)
            tk.events.append(record(Event, ("cell_claimed", i, (("cell", fx.claim),))))
        if fx.visit >= 0:
            cells.visit(fx.visit)
            tk.events.append(record(Event, ("cell_visited", i, (("cell", fx.visit),))))
        if fx.take_blob >= 0:
            cells.take_blob(fx.take_blob)
            self.counters.units_sensed += 1
        if fx.home_release >= 0:
            self.home.release(fx.home_release)
        if fx.home_claim >= 0:
            self.home.claim(fx.home_claim)

    def _commit(self, i: int, mem) -> None:
        """Store robot i's new memory; its arrays follow from its view. A new goal or state
        restarts its progress tracking."""
        old = self.views[i]
        view = self.controller.view(mem)
        self.mems[i] = mem
        self.views[i] = view
        self.robots.derive(i, view)
        if view.goal != old.goal or view.state != old.state:
            self.monitor.reset(i, self.tick)

    def _hand_over(self, g: int, r: int, pos: np.ndarray, tk) -> None:
        """Robot g's buffer moves to robot r in one step (never in two buffers, never in none),
        if r still takes it and is within range; both hear the result."""
        d = float(np.hypot(*(pos[g] - pos[r])))
        if (self.alive[r] and self.controller.takes_handoff(self.mems[r], g)
                and d <= self.transfer_range + HANDOFF_SLACK):
            giver, taker, units = self.controller.hand_over(self.mems[g], self.mems[r])
            self._commit(g, giver)
            self._commit(r, taker)
            tk.events.append(Event("data_transferred", g, (("to", r), ("units", len(units)))))
            self._note(g).handoff = "ok"
            note = self._note(r)
            note.handoff, note.handoff_units = "in", units
        else:
            tk.events.append(Event("handoff_failed", g, (("to", r),)))
            self._note(g).handoff = "failed"


HANDOFF_SLACK = 0.1  # m past the transfer range a hand-off still succeeds (the bodies moved)
