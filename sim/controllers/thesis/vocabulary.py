"""The thesis controller's vocabulary: its states, messages and event kinds, and what each
state means to the engine and the tools (core/controller.py StateInfo)."""

from __future__ import annotations

from enum import IntEnum

from swarmlog.sim.core.controller import StateInfo, Vocabulary


class State(IntEnum):
    DISPATCH = 0
    EXPLORE = 1
    SENSE = 2
    RECRUIT = 3
    EXCHANGE = 4
    AVAILABLE = 5
    TO_EXCHANGE = 6
    RELAY = 7
    DEPOSIT = 8
    RECHARGE = 9
    TERMINATE = 10
    DEAD = 11
    # Task C, energy robots (future work; sim/energy.py)
    PATROL = 12  # an energy robot patrolling its section
    SERVE = 13  # driving to a robot that asked for energy
    GIVE_ENERGY = 14  # transferring energy to it
    REFILL = 15  # to the dock: its store (and battery) filled
    WAIT_ENERGY = 16  # a robot low on energy waiting for an energy robot


class Msg(IntEnum):
    RELAY_REQUEST = 0
    AVAILABLE_RESPONSE = 1
    RELAY_ACCEPT = 2
    RELAY_RELEASE = 3
    RELAY_DECLINE = 4
    DATA_TRANSFER = 5
    TRANSFER_ACK = 6
    RELAY_CONFIRM = 7  # the chosen relayer acknowledges the accept
    RELAY_WITHDRAW = 8  # an applicant that committed elsewhere withdraws its application
    ENERGY_REQUEST = 9  # a robot low on energy asks for an energy robot (broadcast)
    ENERGY_OFFER = 10  # an energy robot offers to come
    ENERGY_ACCEPT = 11  # the robot takes the offer
    ENERGY_RELEASE = 12  # either side drops the deal


STATE_NAMES = tuple(s.name.lower() for s in State)
MSG_NAMES = tuple(m.name.lower() for m in Msg)

# event kinds written to the events channel (the engine's and the controller's)
EVENT_KINDS = (
    "cell_claimed", "cell_released", "cell_visited", "blob_sensed", "data_transferred",
    "handoff_failed", "deposit", "recharge", "robot_dead", "data_lost", "stuck",
    "energy_insufficient", "fault", "run_end", "parked_low_battery",
    "exchange_point", "loss_noticed",  # future work: dynamic exchange points, data-loss handling
    "energy_transferred", "energy_robot",  # future work: energy robots
)

# states in which the battery is checked every tick while the robot moves (not recharge itself)
MOVING_CHECKED = frozenset({State.EXPLORE, State.RECRUIT, State.EXCHANGE, State.TO_EXCHANGE,
                            State.RELAY, State.DEPOSIT, State.TERMINATE, State.AVAILABLE,
                            State.PATROL, State.SERVE})

# state: (task its time counts as, role the replay shows); thesis section 4.3's tasks
_MEANING = {
    State.DISPATCH: ("idle", "gatherer"), State.EXPLORE: ("gatherer", "gatherer"),
    State.SENSE: ("gatherer", "gatherer"), State.RECRUIT: ("exchange", "gatherer"),
    State.EXCHANGE: ("exchange", "gatherer"), State.AVAILABLE: ("idle", "idle"),
    State.TO_EXCHANGE: ("relayer", "relayer"), State.RELAY: ("relayer", "relayer"),
    State.DEPOSIT: ("deposition", "gatherer"), State.RECHARGE: ("recharge", "recharge"),
    State.TERMINATE: ("terminate", "done"), State.DEAD: ("dead", "dead"),
    State.PATROL: ("energy", "energy robot"), State.SERVE: ("energy", "energy robot"),
    State.GIVE_ENERGY: ("energy", "energy robot"), State.REFILL: ("energy", "energy robot"),
    State.WAIT_ENERGY: ("recharge", "waits for energy"),
}
_TO_STATION = {State.DEPOSIT, State.RELAY, State.RECHARGE, State.REFILL}
_RECHARGING = {State.RECHARGE, State.REFILL}

VOCABULARY = Vocabulary(
    states=tuple(StateInfo(
        name=s.name.lower(), task=_MEANING[s][0], role=_MEANING[s][1],
        checked=s in MOVING_CHECKED, decides=s == State.DISPATCH, senses=s == State.SENSE,
        to_station=s in _TO_STATION, recharging=s in _RECHARGING,
        going_home=s == State.TERMINATE, exploring=s == State.EXPLORE) for s in State),
    messages=MSG_NAMES,
    events=EVENT_KINDS,
)
