"""What the engine learns at the start of a tick, before anyone decides: how far every robot
moved and what that cost its battery (deaths included), the radio's deliveries, the faults and
lapsed holdings due, and who must decide now with what it observes."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from swarmlog.numba_setup import bind
from swarmlog.sim.core.apply import Notes
from swarmlog.sim.core.controller import Obs
from swarmlog.sim.core.progress import ticks_of
from swarmlog.sim.core.types import Event, Message, Tick, record
from swarmlog.sim.kernels import ledger
from swarmlog.sim.kernels import motion as kernels

_QUIET = Notes().told()  # what an observation says of the notes when the world left none


class Observing:
    """The engine's first half of a tick (mixed into Simulation, whose state it reads)."""

    def _odometry(self, p64: np.ndarray, th64: np.ndarray, tk: Tick) -> None:
        """Distance moved, angle turned and battery drained since the last tick (from the poses
        the log holds); robots whose battery ran out die."""
        first = self._pos32_prev is None
        c = self.counters
        a = (p64, p64 if first else self._pos32_prev, th64,
             th64 if first else self._theta32_prev, *self._odometry_args, first)
        empty = (self._k_odometry or bind(self, "_k_odometry", ledger.odometry, a))(*a)
        self._pos32_prev, self._theta32_prev = p64, th64
        if not empty:
            return
        for i in np.flatnonzero(self.alive & (self.battery <= 0.0)).tolist():
            self.battery[i] = 0.0
            held = self.views[i].units
            if self.recovery and held:
                self.lapsing.append((tk.t + self.lease_ticks, i, held))
            mem, fx = self.controller.kill(self.mems[i], tk.t)
            self._apply(i, mem, fx, p64, tk)
            self.alive[i] = False
            c.dead += 1
            c.units_lost += len(held)
            c.min_battery[i] = 0.0

    def _radio(self, pos: np.ndarray, tk: Tick) -> dict[int, list[Message]]:
        """One hop for every message in flight; returns each robot's deliveries."""
        inbox: dict[int, list[Message]] = {}
        if self.radio.in_flight:
            deliveries, recs = self.radio.step(pos, self.can_hear & self.alive, tk.t)
            tk.messages.extend(recs)
            for r, m in deliveries:
                inbox.setdefault(r, []).append(m)
        return inbox

    def _observations(self, pos: np.ndarray, inbox: dict[int, list[Message]]) -> Iterator[tuple[int, Obs]]:
        """The robots that must decide this tick, in id order, with what they observe."""
        t = self.tick
        self.robots.steer_followers(pos, self.cfg.robots.radius)
        before, after = self._wake_args
        a = (pos, *before, t, *after, self.cells.free_count() > 0 and t % 10 == 0)
        k = (self._k_wake or bind(self, "_k_wake", kernels.wake_scan, a))(*a)
        woken = self._woken_ids[:k].tolist()
        if inbox or self.notes:
            woken = sorted(set(woken) | set(inbox) | set(self.notes))
        if not woken:  # most ticks of a small swarm: nothing to observe
            return
        free_section, active = -1, 0
        if len(self.section_of):
            free = np.flatnonzero(self.section_of < 0)
            free_section = int(free[0]) if len(free) else -1
            active = len(self.section_of) - len(free)
        cells, home = self.cells, self.home
        # one robot's numbers read through memoryviews: Python numbers straight away (a numpy
        # item made into one costs two to three times as much, for each of six a robot); the
        # observation made as the tuple it is (Obs: a named tuple), by types.record
        arrived, low, partner_d, battery, alive = self._woke_mv
        xy, notes = memoryview(pos), self.notes
        for i in woken:
            if not alive[i]:
                notes.pop(i, None)
                continue
            note = notes.pop(i, None)
            if note is None:
                came, told = arrived[i], _QUIET
            else:
                came, told = arrived[i] or note.arrived, note.told()
            yield i, record(Obs, (t, xy[i, 0], xy[i, 1], battery[i], cells, home, came, low[i],
                                  tuple(inbox.get(i, ())), partner_d[i], *told, free_section,
                                  active))

    def _notice_losses(self, tk: Tick) -> None:
        """recovery.enabled: a robot refreshes its entries in the shared table (the units it
        holds, written when it sensed or received them) while it lives; once a dead robot's
        lease lapses, the swarm reads its units as lost and their cells are visited again."""
        while self.lapsing and self.lapsing[0][0] <= tk.t:
            _, holder, units = self.lapsing.pop(0)
            for colour, cell in units:
                self.cells.revisit(cell, colour)
                tk.events.append(Event("loss_noticed", holder, (("cell", cell), ("colour", colour))))

    def _apply_faults(self, tk: Tick) -> None:
        while self._faults_applied < len(self.faults):
            f = self.faults[self._faults_applied]
            if ticks_of(f.start, self.dt) > tk.t:
                break
            if f.kind == "mute":
                self.can_hear[f.robot] = False
            else:
                self.drain[f.robot] = f.factor
            tk.events.append(Event("fault", f.robot, (("kind", f.kind), ("factor", f.factor))))
            self._faults_applied += 1

    # ---------------------------------------------------------------- motion
