"""The gatherer/relayer hand-off as two pure FSMs exchanging messages (hypothesis, stateful).

A hand-made world stands in for the engine: it carries messages (in any order, or drops them),
lets time pass, moves the two robots closer, and when the gatherer asks for the hand-off it
moves the data as the engine does (`fsm.hand_over`) and tells both robots. Whatever happens,
the data is in exactly one place, nobody is left waiting forever, and every acknowledgement
carries the units that moved.
"""

from __future__ import annotations

from hypothesis import HealthCheck, event, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, rule
from test_fsm import Cells, P, obs

from swarmlog.sim.controllers.thesis import dispatch as fsm
from swarmlog.sim.controllers.thesis.dispatch import Mem
from swarmlog.sim.controllers.thesis.vocabulary import Msg, State
from swarmlog.sim.core.types import Message

G, R = 1, 2
UNITS = ((2, 190),)  # the gatherer's buffer: one unit of colour 2 from cell 190
XP = (7.5, 7.5)


class HandOff(RuleBasedStateMachine):
    @initialize(strategy=st.sampled_from([0, 1]), relayer_battery=st.floats(60.0, 84.85))
    def start(self, strategy, relayer_battery):
        self.p = fsm.replace(P, strategy=strategy)
        self.t = 0
        self.dist = 6.0  # between the two robots
        self.battery = {G: 84.85, R: relayer_battery}
        self.inflight: list[tuple[int, Message]] = []  # (receiver, message)
        self.next_id = 0
        self.moved: tuple = ()  # units the world moved in the hand-off
        self.acks: list[int] = []
        self.deposited: list[tuple[int, int]] = []
        self.notes: dict[int, dict] = {G: {}, R: {}}
        self.m = {G: Mem(id=G, slot=(7.0, 0.5), reach=0.2, buffer=UNITS),
                  R: Mem(id=R, slot=(8.0, 0.5), reach=0.2, state=State.EXPLORE, goal=(7.5, 5.5),
                         cell=82)}
        self._decide(G, x=7.0, y=11.0)  # dispatch: full and far from the sink -> recruit
        assert self.m[G].state == State.RECRUIT

    # -- the world -------------------------------------------------------------------------
    def _where(self, i):
        return (7.0, 11.0) if i == G else (7.5, 11.0 - self.dist)

    def _decide(self, i, inbox=(), **kw):
        x, y = kw.pop("x", None), kw.pop("y", None)
        if x is None:
            x, y = self._where(i)
        note = self.notes[i]
        self.notes[i] = {}
        o = obs(x=x, y=y, tick=self.t, battery=self.battery[i], cells=Cells(), inbox=tuple(inbox),
                handoff=note.get("handoff", ""), handoff_units=note.get("units", ()),
                partner_dist=self.dist, arrived=kw.pop("arrived", False))
        mem, fx = fsm.decide(self.m[i], o, self.p)
        self.m[i] = mem
        for type_, addressee, payload in fx.send:
            msg = Message(self.next_id, type_, i, addressee, self.t, payload)
            self.next_id += 1
            self.inflight.append((G + R - i, msg))  # the other robot hears everything
            if type_ == Msg.TRANSFER_ACK:
                self.acks.append(int(msg.get("units")))
        if fx.deposit:
            self.deposited += list(fx.deposit)
        if fx.recharge:
            self.battery[i] = self.p.capacity
        if fx.handoff >= 0:
            self._hand_over(i, fx.handoff)

    def _hand_over(self, g, r):
        mr = self.m[r]
        if mr.state == State.TO_EXCHANGE and mr.partner == g and self.dist <= self.p.transfer_range + 0.1:
            self.m[g], self.m[r], self.moved = fsm.hand_over(self.m[g], mr)
            event("handed over")  # shown by --hypothesis-show-statistics
            self.notes[g], self.notes[r] = {"handoff": "ok"}, {"handoff": "in", "units": self.moved}
        else:
            self.notes[g] = {"handoff": "failed"}

    # -- what the world does next ---------------------------------------------------------
    def _natural(self):
        """The protocol's own next step: deliver what is in flight, the relayer finishes its
        cell, the two robots close in, or time runs to the next timer."""
        if self.inflight:
            self._deliver(0)
        elif any(self.notes.values()):
            self._wake()
        elif self.m[R].state == State.EXPLORE:
            self._decide(R, arrived=True)  # its cell (no blob) done: dispatch again
        elif self.m[G].state == State.EXCHANGE and self.dist > self.p.transfer_range:
            self.dist = max(0.3, self.dist - 0.8)
            self._decide(G)
        else:
            wakes = [self.m[i].wake for i in (G, R) if self.m[i].wake > self.t]
            if wakes:
                self._advance(min(wakes) - self.t)

    def _deliver(self, k):
        to, msg = self.inflight.pop(k % len(self.inflight))
        self._decide(to, inbox=(msg,))

    def _advance(self, ticks):
        self.t += ticks
        self._wake()

    def _wake(self):
        for i in (G, R):
            if self.m[i].wake >= 0 and self.m[i].wake <= self.t or self.notes[i]:
                self._decide(i)

    # mostly the protocol's own pace, sometimes a lost, late or reordered message, a delay, or
    # the relayer drifting away
    @rule(kind=st.sampled_from(["natural"] * 8 + ["drop", "any", "wait", "late", "away"]),
          k=st.integers(0, 50))
    def step(self, kind, k):
        if kind == "natural" or not self.inflight and kind in ("drop", "any"):
            self._natural()
        elif kind == "drop":
            self.inflight.pop(k % len(self.inflight))
        elif kind == "any":
            self._deliver(k)
        elif kind == "wait":
            self._advance(1 + k % 20)
        elif kind == "late":
            self._advance(100 + 30 * k)
        else:
            self.dist = min(6.0, self.dist + 1.0)

    # -- what must always hold --------------------------------------------------------------
    @invariant()
    def data_is_in_exactly_one_place(self):
        held = list(self.m[G].buffer) + list(self.m[R].buffer) + self.deposited
        assert sorted(held) == sorted(UNITS), held

    @invariant()
    def every_ack_carries_the_units_moved(self):
        for units in self.acks:
            assert units == len(self.moved) == len(UNITS), (self.acks, self.moved)

    @invariant()
    def data_with_the_relayer_means_relaying(self):
        if self.m[R].buffer:
            assert self.m[R].relayed and self.m[R].state in (State.RELAY, State.RECHARGE)

    @invariant()
    def nobody_waits_without_a_timer(self):
        for i in (G, R):
            m = self.m[i]
            if m.state in (State.RECRUIT, State.EXCHANGE, State.TO_EXCHANGE, State.AVAILABLE):
                pending = self.notes[i] or any(to == i for to, _ in self.inflight)
                assert m.wake >= 0 or m.phase == "handoff" and pending, (i, m)


TestHandOff = HandOff.TestCase
TestHandOff.settings = settings(max_examples=200, stateful_step_count=50, deadline=None,
                                suppress_health_check=[HealthCheck.too_slow])
