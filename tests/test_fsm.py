"""The task-allocation FSM as tables: no physics, no engine."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmlog.sim import load_config
from swarmlog.sim.controllers.thesis.dispatch import (
    Applicant,
    Mem,
    Obs,
    Request,
    decide,
    dispatch,
    kill,
    needed_energy,
)
from swarmlog.sim.controllers.thesis.dispatch import Effects as Fx
from swarmlog.sim.controllers.thesis.memory import replace  # memories are named tuples
from swarmlog.sim.controllers.thesis.params import fsm_params
from swarmlog.sim.controllers.thesis.vocabulary import Msg, State
from swarmlog.sim.core.types import Message

# the thesis default's parameters, with the numbers these tables are written for
P = replace(
    fsm_params(load_config(None, [])),
    capacity=84.85, lam=1.0, margin=0.2, reserve=1.0, buffer_capacity=1,
    sinks=((6.5, 0.5),), docks=((8.5, 0.5),), xps=((2.5, 7.5), (7.5, 7.5), (12.5, 7.5)),
    strategy=1, far_threshold=7.5, area_radius=0.5, reach=0.2, term_reach=0.2, side=15.0,
    keepout=0.8,
    timeout_ticks=100, sense_ticks=20, transfer_ticks=10, transfer_range=0.5,
    rendezvous_ticks=1200, confirm_ticks=20, standby_ticks=100, idle_ticks=10, charge_ticks=0,
    store_capacity=0.0,
)


class Cells:
    """A stand-in for the shared table: a list of free cells with centres."""

    def __init__(self, free=((112, (7.5, 7.5)),), blobs=None, all_visited=None):
        self.free = dict(free)
        self.blobs = blobs or {}
        self.visited_all = not self.free if all_visited is None else all_visited

    def nearest(self, x, y, exclude=-1):
        cand = [(math.hypot(cx - x, cy - y), c) for c, (cx, cy) in self.free.items() if c != exclude]
        return min(cand)[1] if cand else -1

    def centre(self, cell):
        return self.free.get(cell) or ((cell % 15) + 0.5, (cell // 15) + 0.5)

    def free_count(self):
        return len(self.free)

    def all_visited(self):
        return self.visited_all

    def unvisited(self):
        return 0 if self.visited_all else 1 + len(self.free)

    def blob_at(self, cell):
        return self.blobs.get(cell, -1)


def obs(x=7.5, y=3.0, battery=84.85, cells=None, tick=0, **kw):
    return Obs(tick=tick, x=x, y=y, battery=battery, cells=cells or Cells(), **kw)


def mem(state=State.DISPATCH, **kw):
    kw.setdefault("reach", 0.2)
    return Mem(id=kw.pop("id", 3), slot=(7.25, 0.5), state=state, **kw)


def msg(type_, sender, addressee=-1, tick=0, **payload):
    return Message(0, type_, sender, addressee, tick, tuple(payload.items()))


FULL = ((1, 200),)


# -- dispatch priorities (fsm.dispatch) --
@pytest.mark.parametrize("case, m, o, expect", [
    ("battery too low for the nearest cell", mem(), obs(battery=5.0), State.RECHARGE),
    ("full, far from the sink, exchange point nearer", mem(buffer=FULL), obs(x=7.0, y=11.0), State.RECRUIT),
    ("full, near the sink", mem(buffer=FULL), obs(x=7.0, y=3.0), State.DEPOSIT),
    ("full, far, too little energy even for the exchange", mem(buffer=FULL),
     obs(x=7.0, y=11.0, battery=12.0), State.RECHARGE),
    ("full, far, battery low for anything", mem(buffer=FULL), obs(x=7.0, y=14.0, battery=5.0), State.RECHARGE),
    ("holding data, no cells left", mem(buffer=FULL), obs(cells=Cells(free=())), State.DEPOSIT),
    ("empty buffer, open request heard", mem(heard=(Request(7, 1, 1, 400, 500),)), obs(), State.AVAILABLE),
    ("request heard but expired", mem(heard=(Request(7, 1, 1, 5, 5),)), obs(tick=10), State.EXPLORE),
    ("request heard, its slot closed", mem(heard=(Request(7, 1, 1, 5, 500),)), obs(tick=10), State.EXPLORE),
    ("no free cell but cells still unvisited: idle", mem(), obs(cells=Cells(free=(), all_visited=False)),
     State.AVAILABLE),
    ("cells remain", mem(), obs(), State.EXPLORE),
    ("nothing left", mem(), obs(cells=Cells(free=())), State.TERMINATE),
])
def test_dispatch_priorities(case, m, o, expect):
    fx = Fx()
    out = dispatch(m, o, P, fx, "test")
    assert out.state == expect, case
    assert [t[:2] for t in fx.transitions] == [(State.DISPATCH, expect)], case  # no detour
    # from another state, dispatch is entered first (and logged), then left for the same task
    fx2 = Fx()
    out2 = dispatch(replace(m, state=State.SENSE), o, P, fx2, "test")
    assert out2.state == expect, case
    assert [t[:2] for t in fx2.transitions] == [(State.SENSE, State.DISPATCH), (State.DISPATCH, expect)]


def test_explore_claims_the_nearest_cell_and_drives_to_its_centre():
    cells = Cells(free=((10, (10.5, 0.5)), (40, (10.5, 2.5)), (37, (7.5, 2.5))))
    out, fx = decide(mem(), obs(x=7.5, y=3.0, cells=cells), P)
    assert out.state == State.EXPLORE and out.cell == 37 and fx.claim == 37
    assert out.goal == (7.5, 2.5) and out.tail == pytest.approx(math.hypot(1.0, 2.0))


def test_battery_check_is_alg6_with_margin_and_reserve():
    assert needed_energy(P, (0.0, 0.0), (3.0, 4.0), 10.0) == pytest.approx((5 + 10) * 1.2 + 1)


def test_low_battery_while_exploring_releases_the_claim():
    m = mem(State.EXPLORE, goal=(7.5, 7.5), cell=112)
    out, fx = decide(m, obs(battery_low=True), P)
    assert out.state == State.RECHARGE and fx.release == 112 and out.goal == (8.5, 0.5)


def test_sense_rotates_then_stores_the_unit():
    cells = Cells(blobs={112: 2})
    m = mem(State.EXPLORE, goal=(7.5, 7.5), cell=112)
    out, fx = decide(m, obs(arrived=True, cells=cells, tick=50), P)
    assert out.state == State.SENSE and fx.visit == 112 and out.wake == 70 and out.buffer == ()
    out2, fx2 = decide(out, obs(cells=cells, tick=70, x=7.5, y=7.5), P)
    assert out2.buffer == ((2, 112),) and fx2.take_blob == 112
    assert out2.state in (State.DEPOSIT, State.RECRUIT)  # full: dispatch chose a delivery


def test_sense_without_blob_takes_no_time():
    m = mem(State.EXPLORE, goal=(7.5, 7.5), cell=112)
    out, fx = decide(m, obs(arrived=True, tick=50), P)
    assert [t[1] for t in fx.transitions][:2] == [State.SENSE, State.DISPATCH]
    assert out.buffer == ()


@pytest.mark.parametrize("m, o", [
    (dict(), dict()),  # on to the nearest free cell
    (dict(buffer=FULL), dict(x=7.0, y=11.0)),  # full (a unit from before), far: recruit
    (dict(buffer=FULL), dict(cells=Cells(free=()))),  # holding data, no cells left: deposit
    (dict(heard=(Request(7, 1, 1, 400, 500),)), dict()),  # an open request: available
    (dict(), dict(battery=5.0)),  # too little for the next cell: recharge
    (dict(), dict(cells=Cells(free=(), all_visited=False))),  # idle
    (dict(), dict(cells=Cells(free=()))),  # nothing left: terminate
    # (holding a home slot, never so while exploring: the long way, which gives it back on
    # entering sense, before a task that would keep it)
    (dict(home=4, heard=(Request(7, 1, 1, 400, 500),)), dict()),
])
@pytest.mark.parametrize("blob", [None, 2])  # a blob sensed in 0 s (sense_ticks 0)
def test_a_cell_with_nothing_to_wait_for_is_left_as_the_way_through_sensing_leaves_it(m, o, blob):
    # an exploring robot that arrives at a cell with no blob (or one sensed in no time) goes
    # through sensing to the dispatcher in one decision, its sensing memory not made
    # (dispatch._explore): the same memory and effects as entering sense and leaving it by
    # _sense, whatever comes next
    from swarmlog.sim.controllers.thesis.dispatch import _sense
    from swarmlog.sim.controllers.thesis.moves import enter
    p = P if blob is None else replace(P, sense_ticks=0)
    o = dict(o)  # (the case's own dict is shared by both blobs)
    cells = o.pop("cells", Cells())
    cells.blobs = {} if blob is None else {112: blob}
    m = mem(State.EXPLORE, goal=(7.5, 7.5), cell=112, **m)
    o = obs(arrived=True, tick=50, cells=cells, **o)
    out, fx = decide(m, o, p)
    want_fx = Fx(visit=112)
    colour = -1 if blob is None else blob
    want = _sense(enter(m, want_fx, State.SENSE, "arrived", phase=str(colour), wake=50), o, p,
                  want_fx)
    assert out == want and fx == want_fx
    assert fx.transitions[0] == (State.EXPLORE, State.SENSE, "arrived")
    assert fx.transitions[1] == (State.SENSE, State.DISPATCH, "no_blob" if blob is None else "sensed")
    assert fx.take_blob == (-1 if blob is None else 112)


APPS = (Applicant(5, 80.0, 4.0), Applicant(9, 60.0, 1.0), Applicant(2, 70.0, 2.0))


def recruiting(**kw):
    """A gatherer in its recruitment slot (request 3_000_000, closes at 100, standby to 200)."""
    base = dict(buffer=FULL, xp=1, request=3_000_000, applicants=APPS, wake=100, deadline=200)
    return mem(State.RECRUIT, **(base | kw))


def sends(fx, type_):
    return [s[1] for s in fx.send if s[0] == type_]


@pytest.mark.parametrize("strategy, expect, rest", [(0, 5, [2, 9]), (1, 9, [2, 5])])
def test_relayer_choice_by_strategy_then_confirmation(strategy, expect, rest):
    p = replace(P, strategy=strategy)
    out, fx = decide(recruiting(), obs(tick=100, x=7.0, y=11.0), p)
    # the best applicant is accepted; the runners-up are not released yet: they are on standby
    assert out.state == State.RECRUIT and out.phase == "confirm" and out.partner == expect
    assert fx.send == [(Msg.RELAY_ACCEPT, expect, (("request", 3_000_000), ("xp", 1)))]
    assert out.wake == 100 + P.confirm_ticks and out.goal is None  # recruits in place
    conf = msg(Msg.RELAY_CONFIRM, expect, 3, request=3_000_000)
    out2, fx2 = decide(out, obs(tick=105, x=7.0, y=11.0, inbox=(conf,)), p)
    assert out2.state == State.EXCHANGE and out2.partner == expect and out2.goal == (7.5, 7.5)
    assert sorted(sends(fx2, Msg.RELAY_RELEASE)) == rest and fx2.retire == Msg.RELAY_REQUEST  # request closed
    assert out2.deadline == 105 + P.rendezvous_ticks


@pytest.mark.parametrize("strategy", [0, 1])
def test_ties_go_to_the_lowest_id(strategy):
    p = replace(P, strategy=strategy)
    apps = (Applicant(8, 50.0, 2.0), Applicant(4, 50.0, 2.0))
    out, _ = decide(recruiting(applicants=apps), obs(tick=100, x=7.0, y=11.0), p)
    assert out.partner == 4


def test_recruitment_timeout_without_applicants_deposits_itself():
    m = recruiting(applicants=())
    assert decide(m, obs(tick=99, x=7.0, y=11.0), P)[0].state == State.RECRUIT
    out, fx = decide(m, obs(tick=100, x=7.0, y=11.0), P)
    assert out.state == State.DEPOSIT and out.goal == (6.5, 0.5) and fx.retire == Msg.RELAY_REQUEST


def test_responses_are_collected_only_for_our_open_slot():
    m = recruiting(applicants=(), request=11)
    good = msg(Msg.AVAILABLE_RESPONSE, 6, 3, request=11, energy=50.0, dist=2.0)
    again = msg(Msg.AVAILABLE_RESPONSE, 6, 3, request=11, energy=49.0, dist=2.5)
    stale = msg(Msg.AVAILABLE_RESPONSE, 7, 3, request=10, energy=90.0, dist=1.0)
    out, fx = decide(m, obs(tick=20, inbox=(good, again, stale)), P)
    assert out.applicants == (Applicant(6, 49.0, 2.5),)  # one entry per robot, the latest
    assert fx.send == [(Msg.RELAY_RELEASE, 7, (("request", 10),))]  # a stale applicant is freed
    late = msg(Msg.AVAILABLE_RESPONSE, 8, 3, request=11, energy=50.0, dist=2.0)
    _, fx2 = decide(replace(out, phase="confirm", partner=6, wake=130), obs(tick=110, inbox=(late,)), P)
    assert fx2.send == [(Msg.RELAY_RELEASE, 8, (("request", 11),))]  # the slot has closed


def test_lost_accept_or_lost_confirmation_falls_back_to_the_next_standby_applicant():
    out, _ = decide(recruiting(), obs(tick=100, x=7.0, y=11.0), P)  # accepts 9 (strategy 1)
    assert out.partner == 9
    # nothing comes back within confirm_timeout: the accept or the confirmation was lost
    assert decide(out, obs(tick=100 + P.confirm_ticks - 1), P)[0].partner == 9
    out2, fx2 = decide(out, obs(tick=100 + P.confirm_ticks), P)
    assert fx2.send == [(Msg.RELAY_RELEASE, 9, (("request", 3_000_000),)),  # if 9 did commit
                        (Msg.RELAY_ACCEPT, 2, (("request", 3_000_000), ("xp", 1)))]
    assert out2.state == State.RECRUIT and out2.partner == 2 and out2.applicants == (APPS[0],)


def test_decline_or_withdrawal_tries_the_next_applicant_then_deposits():
    out, _ = decide(recruiting(), obs(tick=100, x=7.0, y=11.0), P)  # accepts 9
    out, fx = decide(out, obs(tick=103, inbox=(msg(Msg.RELAY_DECLINE, 9, 3, request=3_000_000),)), P)
    assert out.partner == 2 and sends(fx, Msg.RELAY_ACCEPT) == [2]
    out, fx = decide(out, obs(tick=106, inbox=(msg(Msg.RELAY_WITHDRAW, 2, 3, request=3_000_000),)), P)
    assert out.partner == 5 and sends(fx, Msg.RELAY_ACCEPT) == [5]
    out, fx = decide(out, obs(tick=109, inbox=(msg(Msg.RELAY_DECLINE, 5, 3, request=3_000_000),)), P)
    assert out.state == State.DEPOSIT and out.buffer == FULL and fx.retire == Msg.RELAY_REQUEST


def test_no_fallback_once_the_standby_has_ended():
    out, _ = decide(recruiting(deadline=110), obs(tick=100, x=7.0, y=11.0), P)  # accepts 9
    out2, fx2 = decide(out, obs(tick=120), P)  # confirm timeout after the standby window
    assert out2.state == State.DEPOSIT
    assert sorted(sends(fx2, Msg.RELAY_RELEASE)) == [2, 5, 9] and not sends(fx2, Msg.RELAY_ACCEPT)


def test_withdrawn_applicant_is_not_chosen():
    m = recruiting()
    out, _ = decide(m, obs(tick=50, inbox=(msg(Msg.RELAY_WITHDRAW, 9, 3, request=3_000_000),)), P)
    assert [a.robot for a in out.applicants] == [5, 2]
    out2, _ = decide(out, obs(tick=100, x=7.0, y=11.0), P)
    assert out2.partner == 2


def _standby(**kw):
    reqs = (Request(1, 1, 0, 100, 200), Request(2, 2, 2, 100, 200))
    return mem(State.AVAILABLE, **({"heard": reqs, "answered": (1, 2), "wake": 10} | kw))


def test_an_accepted_robot_confirms_withdraws_elsewhere_and_declines_later_accepts():
    acc1 = msg(Msg.RELAY_ACCEPT, 1, 3, request=1, xp=0)
    acc2 = msg(Msg.RELAY_ACCEPT, 2, 3, request=2, xp=2)
    out, fx = decide(_standby(), obs(tick=50, inbox=(acc1, acc2)), P)
    assert out.state == State.TO_EXCHANGE and out.partner == 1 and out.goal == (2.5, 7.5)
    assert fx.send == [(Msg.RELAY_CONFIRM, 1, (("request", 1),)),
                       (Msg.RELAY_WITHDRAW, 2, (("request", 2),)),
                       (Msg.RELAY_DECLINE, 2, (("request", 2),))]
    assert out.deadline == 50 + P.rendezvous_ticks and out.heard == ()


def test_a_runner_up_on_standby_takes_a_fallback_accept():
    # its gatherer chose someone else first; nothing released it, so it is still available
    m = _standby(heard=(Request(1, 1, 0, 100, 200),), answered=(1,))
    out, _ = decide(m, obs(tick=150), P)  # woken by its timer inside the standby window
    assert out.state == State.AVAILABLE and 150 < out.wake <= 200
    out2, fx2 = decide(out, obs(tick=160, inbox=(msg(Msg.RELAY_ACCEPT, 1, 3, request=1, xp=0),)), P)
    assert out2.state == State.TO_EXCHANGE and sends(fx2, Msg.RELAY_CONFIRM) == [1]


def test_available_answers_with_energy_and_distance():
    m = replace(mem(), state=State.EXPLORE, goal=(7.5, 7.5), cell=112)
    o = obs(x=7.5, y=5.5, battery=60.0)
    req = msg(Msg.RELAY_REQUEST, 1, -1, tick=0, request=1, xp=1, closes=100, expires=200)
    out, fx = decide(m, replace(o, inbox=(req,)), P)
    assert out.state == State.EXPLORE and out.heard == (Request(1, 1, 1, 100, 200),)
    assert fx.send == []  # heard, but keeps exploring: it volunteers once its task is done
    fx2 = Fx()
    out2 = dispatch(out, replace(o, tick=5), P, fx2, "sensed")
    assert out2.state == State.AVAILABLE and out2.answered == (1,)
    assert fx2.send == [(Msg.AVAILABLE_RESPONSE, 1, (("request", 1), ("energy", 60.0), ("dist", 2.0)))]


def test_available_goes_back_to_work_when_released_or_when_the_standby_ends():
    m = _standby(heard=(Request(1, 1, 0, 100, 120),), answered=(1,))
    out, _ = decide(m, obs(tick=60, inbox=(msg(Msg.RELAY_RELEASE, 1, 3, request=1),)), P)
    assert out.state == State.EXPLORE
    assert decide(m, obs(tick=119), P)[0].state == State.AVAILABLE
    assert decide(m, obs(tick=120), P)[0].state == State.EXPLORE


def test_an_idle_robot_waits_for_work_and_terminates_only_when_every_cell_is_visited():
    fx = Fx()
    idle = dispatch(mem(), obs(cells=Cells(free=(), all_visited=False)), P, fx, "t")
    assert idle.state == State.AVAILABLE and idle.wake == P.idle_ticks and idle.goal is None
    still, _ = decide(idle, obs(tick=10, cells=Cells(free=(), all_visited=False)), P)
    assert still.state == State.AVAILABLE and still.wake == 20
    back, _ = decide(still, obs(tick=20), P)  # a claim was released: a cell is free again
    assert back.state == State.EXPLORE
    done, _ = decide(still, obs(tick=20, cells=Cells(free=(), all_visited=True)), P)
    assert done.state == State.TERMINATE


def test_rendezvous_timeout():
    g = mem(State.EXCHANGE, buffer=FULL, xp=1, request=1, partner=5, deadline=1200, wake=1200)
    out, fx = decide(g, obs(tick=1200, x=7.5, y=7.5), P)
    assert out.state == State.DEPOSIT and out.buffer == FULL
    assert (Msg.RELAY_RELEASE, 5, (("request", 1),)) in fx.send
    r = mem(State.TO_EXCHANGE, partner=1, xp=1, request=1, deadline=1200, wake=1200, goal=(7.5, 7.5))
    out_r, _ = decide(r, obs(tick=1200), P)
    assert out_r.state not in (State.TO_EXCHANGE, State.RELAY)


def test_transfer_starts_in_range_and_hands_off_after_transfer_time():
    g = mem(State.EXCHANGE, buffer=FULL, xp=1, request=1, partner=5, deadline=1200, wake=1200)
    out, fx = decide(g, obs(tick=10, partner_dist=0.4), P)
    assert out.phase == "transfer" and out.wake == 20
    assert fx.send[0][0] == Msg.DATA_TRANSFER
    out2, fx2 = decide(out, obs(tick=20), P)
    assert fx2.handoff == 5 and out2.phase == "handoff"
    out3, _ = decide(replace(out2, buffer=()), obs(tick=21, handoff="ok"), P)
    assert out3.state != State.EXCHANGE and out3.buffer == ()


def test_relayer_takes_the_data_to_the_sink_as_relayer():
    r = mem(State.TO_EXCHANGE, partner=1, xp=1, request=1, deadline=1200, wake=1200, buffer=FULL)
    # the world has moved the unit into r's buffer already and says what it moved
    out, fx = decide(r, obs(tick=30, x=7.5, y=7.5, handoff="in", handoff_units=FULL), P)
    assert out.state == State.RELAY and out.relayed and out.goal == (6.5, 0.5)
    assert out.buffer == FULL  # not added twice
    assert fx.send[0] == (Msg.TRANSFER_ACK, 1, (("request", 1), ("units", 1)))
    out2, fx2 = decide(out, obs(tick=300, x=6.5, y=0.6, arrived=True), P)
    assert fx2.deposit == FULL and fx2.deposit_role == "relayer" and out2.buffer == ()


def test_recharge_then_deposit_when_holding_data():
    m = mem(State.RECHARGE, goal=(8.5, 0.5), buffer=FULL)
    out, fx = decide(m, obs(x=8.5, y=0.6, arrived=True, battery=3.0), P)
    assert fx.recharge and out.state == State.DEPOSIT


def test_kill_loses_the_data_and_says_so():
    m = mem(State.DEPOSIT, buffer=FULL, goal=(6.5, 0.5))
    out, fx = kill(m, 10)
    assert out.state == State.DEAD and out.buffer == ()
    assert [e.kind for e in fx.events] == ["robot_dead", "data_lost"]


def test_terminate_parks_and_wakes_when_work_appears():
    m = mem(State.TERMINATE, goal=(7.25, 0.5))
    parked, _ = decide(m, obs(arrived=True, cells=Cells(free=())), P)
    assert parked.phase == "parked" and parked.goal is None
    again, _ = decide(parked, obs(cells=Cells()), P)
    assert again.state == State.EXPLORE


@settings(max_examples=300, deadline=None)
@given(battery=st.floats(0.5, 200), x=st.floats(0.1, 14.9), y=st.floats(0.1, 14.9),
       held=st.integers(0, 1), nfree=st.integers(0, 3))
def test_dispatch_never_picks_a_goal_it_cannot_afford(battery, x, y, held, nfree):
    cells = Cells(free=tuple((c, (c + 0.5, 14.5)) for c in range(nfree)))
    m = mem(buffer=FULL if held else ())
    o = obs(x=x, y=y, battery=battery, cells=cells)
    fx = Fx()
    out = dispatch(m, o, P, fx, "t")
    assert out.state != State.DISPATCH
    if out.state != State.RECHARGE and out.goal is not None and battery < P.capacity:
        assert battery >= needed_energy(P, (x, y), out.goal, out.tail)
    if held:
        assert out.state in (State.RECRUIT, State.DEPOSIT, State.RECHARGE)


def test_a_parked_robot_steps_aside_for_a_stuck_one_and_parks_again():
    m = mem(State.TERMINATE, phase="parked")  # its slot: (7.25, 0.5)
    out, _ = decide(m, obs(x=7.25, y=0.5, make_way=(7.25, 0.2)), P)  # the stuck one is south
    assert out.phase == "aside" and out.goal == pytest.approx((7.25, 1.1))
    back, _ = decide(out, obs(x=7.25, y=1.1, arrived=True), P)
    assert back.phase == "" and back.goal == (7.25, 0.5)
    parked, _ = decide(back, obs(x=7.25, y=0.5, arrived=True, cells=Cells(free=())), P)
    assert parked.phase == "parked"


def test_terminating_with_a_low_battery_parks_where_it_is():
    m = mem(State.TERMINATE, goal=(7.25, 0.5))
    out, fx = decide(m, obs(x=3.0, y=6.0, battery=2.0, battery_low=True), P)
    assert out.state == State.TERMINATE and out.phase == "parked" and out.goal is None
    assert [e.kind for e in fx.events] == ["parked_low_battery"]
    # but not in a station's approach: there it goes to the dock, which is right there
    out2, _ = decide(m, obs(x=8.5, y=1.0, battery=2.0, battery_low=True), P)
    assert out2.state == State.RECHARGE


def test_terminate_takes_the_home_slot_the_table_gives_and_gives_it_back():
    class Home:
        def choose(self, x, y):
            return 4

        def position(self, slot):
            return (9.75, 0.75) if slot == 4 else (0.0, 0.0)
    fx = Fx()
    out = dispatch(mem(), obs(cells=Cells(free=()), home=Home()), P, fx, "t")
    assert out.state == State.TERMINATE and out.home == 4 and out.goal == (9.75, 0.75)
    assert fx.home_claim == 4
    woken, fx2 = decide(replace(out, phase="parked", goal=None), obs(cells=Cells()), P)
    assert woken.state == State.EXPLORE and fx2.home_release == 4 and woken.home == -1


@pytest.mark.parametrize("answer_one, first, after_release", [(True, [2], [1]), (False, [1, 2], [])])
def test_an_idle_robot_applies_to_one_request_at_a_time(answer_one, first, after_release):
    # thesis 3.4.3 (Available/Idle): it answers a gatherer and stays until that gatherer has
    # chosen; task.answer = every applies to every open request at once
    p = replace(P, answer_one=answer_one)
    cells = Cells(free=(), all_visited=False)  # nothing to explore: it stays available
    reqs = (Request(1, 1, 0, 150, 250), Request(2, 2, 2, 80, 120))  # 2's slot closes first
    out, fx = decide(mem(State.AVAILABLE, heard=reqs, wake=10), obs(tick=10, cells=cells), p)
    assert out.state == State.AVAILABLE and sends(fx, Msg.AVAILABLE_RESPONSE) == first
    out2, fx2 = decide(out, obs(tick=20, cells=cells, inbox=(msg(Msg.RELAY_RELEASE, 2, 3, request=2),)), p)
    assert out2.state == State.AVAILABLE and sends(fx2, Msg.AVAILABLE_RESPONSE) == after_release
    if answer_one:  # the end of a standby frees it as a release does
        out3, fx3 = decide(out, obs(tick=120, cells=cells), p)
        assert sends(fx3, Msg.AVAILABLE_RESPONSE) == [1] and 2 not in [r.id for r in out3.heard]
        # the response-threshold model's stimulus is every request it could serve (two here)
        assert len(_servable_requests(out, obs(tick=10, cells=cells), p)) == 2


def _servable_requests(m, o, p):
    from swarmlog.sim.controllers.thesis.relay import _servable
    return _servable(m, o, p)


@settings(max_examples=300, deadline=None)
@given(st.data())
def test_what_a_robot_heard_stays_sorted_and_its_standby_is_the_answered_open_ones(data):
    """A robot's heard requests are kept sorted by id, each once, however they arrive (the
    relay protocol looks its answers up in them by bisection), and its standby is every
    answered request still open, in id order: the scan of all it heard, computed so."""
    from swarmlog.sim.controllers.thesis.relay import _standby, on_message
    ids = data.draw(st.lists(st.integers(0, 40), max_size=12))
    m = mem(State.EXPLORE)  # (a robot at work: it only notes the requests)
    first: dict[int, int] = {}
    for k, rid in enumerate(ids):  # requests heard in any order, some twice
        first.setdefault(rid, k)
        req = msg(Msg.RELAY_REQUEST, 100 + rid, -1, request=rid, xp=0, closes=5 + rid,
                  expires=10 + 3 * rid + k)
        m = on_message(m, obs(tick=k), P, Fx(), req)
    assert [r.id for r in m.heard] == sorted(set(ids))
    assert all(r.expires == 10 + 3 * r.id + first[r.id] for r in m.heard)  # the first kept
    answered = tuple(sorted(data.draw(st.sets(st.integers(-2, 45), max_size=8))))
    m = replace(m, answered=answered)
    tick = data.draw(st.integers(-1, 150))
    want = [r for r in m.heard if r.id in set(answered) and r.expires > tick]
    assert _standby(m, tick) == want
