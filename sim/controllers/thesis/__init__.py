"""The thesis's dynamic task allocation (its chapter 3) as a controller (core/controller.py):
memory.py (what a robot knows), vocabulary.py (its states and what they mean), dispatch.py (the
dispatcher and the gathering, deposit, recharge and terminate states), relay.py (the relay
protocol), energy.py (the energy robots of its future work), moves.py (what they share), and
params.py (its parameters, from the config)."""

from __future__ import annotations

from swarmlog import __version__
from swarmlog.sim.controllers.thesis import dispatch
from swarmlog.sim.controllers.thesis.memory import FsmParams, Mem, replace
from swarmlog.sim.controllers.thesis.params import fsm_params
from swarmlog.sim.controllers.thesis.vocabulary import VOCABULARY, Msg, State
from swarmlog.sim.core.controller import View
from swarmlog.sim.core.types import lookup, record

# addressed relay-protocol and energy messages carried until their addressee has them
_PERSIST_ADDRESSED = frozenset({Msg.AVAILABLE_RESPONSE, Msg.RELAY_ACCEPT, Msg.RELAY_CONFIRM,
                                Msg.RELAY_DECLINE, Msg.RELAY_WITHDRAW, Msg.RELAY_RELEASE,
                                Msg.ENERGY_OFFER, Msg.ENERGY_ACCEPT, Msg.ENERGY_RELEASE})


# (an enum member read off its class costs 70 ns, a module global 15: view runs every decision)
_TERMINATE, _EXCHANGE, _AVAILABLE = State.TERMINATE, State.EXCHANGE, State.AVAILABLE


class ThesisController:
    """The thesis's controller: its FSM (dispatch.decide) behind the engine's seam."""

    name = "thesis"
    version = __version__
    vocabulary = VOCABULARY

    def params(self, cfg, world) -> FsmParams:
        return fsm_params(cfg)

    def initial(self, i: int, slot, p: FsmParams) -> Mem:
        """Robot i at its start slot; with fixed energy robots (chargers.mode = fixed) the last
        chargers.count robots are the energy robots of the sections, in order."""
        m = Mem(id=i, slot=(float(slot[0]), float(slot[1])), reach=p.reach)
        first = p.robots - p.chargers
        if p.chargers and not p.chargers_dynamic and i >= first:
            m = replace(m, section=i - first, store=p.store_capacity)
        return m

    decide = staticmethod(dispatch.decide)  # (the FSM's own function: no frame of ours around it)

    def kill(self, m: Mem, tick: int):
        return dispatch.kill(m, tick)

    def hand_over(self, giver: Mem, taker: Mem):
        return dispatch.hand_over(giver, taker)

    def takes_handoff(self, taker: Mem, giver: int) -> bool:
        """The relayer still on its way to this gatherer takes its data."""
        return taker.state == State.TO_EXCHANGE and taker.partner == giver

    def view(self, m: Mem) -> View:
        """What the engine's arrays hold of m (once per decision: made by types.record from a
        plain tuple; View._make cost twice as much, the keyword __new__ more)."""
        state, phase = m.state, m.phase
        parked = state == _TERMINATE and phase == "parked"
        return record(View, (int(state), m.goal, m.reach, m.tail, m.wake, m.partner, m.follow,
                             state == _EXCHANGE and phase == "" and m.partner >= 0,
                             parked, parked or (state == _AVAILABLE and m.goal is None),
                             m.buffer, m.section))

    def persist_until(self, type_: int, payload: tuple, tick: int, p: FsmParams) -> int:
        """With comm.persist, relay-protocol messages stay in the swarm (virtual stigmergy): an
        open request until its slot closes, an addressed one until its addressee has it or the
        confirmation window has passed. -1: an ordinary message."""
        if not p.persist:
            return -1
        if type_ == Msg.RELAY_REQUEST:
            return int(lookup(payload, "closes", -1))
        if type_ == Msg.ENERGY_REQUEST:
            return int(lookup(payload, "until", -1))
        if type_ in _PERSIST_ADDRESSED:
            return tick + p.confirm_ticks
        return -1
