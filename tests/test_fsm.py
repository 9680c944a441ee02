"""The task-allocation FSM as tables: no physics, no engine."""

import math
from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmlog.sim.fsm import (
    Applicant,
    FsmParams,
    Mem,
    Obs,
    Request,
    decide,
    dispatch,
    kill,
    needed_energy,
)
from swarmlog.sim.fsm import Effects as Fx
from swarmlog.sim.types import Message, Msg, State

P = FsmParams(
    capacity=84.85, lam=1.0, margin=0.2, reserve=1.0, buffer_capacity=1,
    sinks=((6.5, 0.5),), docks=((8.5, 0.5),), xps=((2.5, 7.5), (7.5, 7.5), (12.5, 7.5)),
    strategy=1, far_threshold=7.5, area_radius=0.5, reach=0.2, term_reach=0.2,
    timeout_ticks=100, sense_ticks=20, transfer_ticks=10, transfer_range=0.5,
    rendezvous_ticks=1200, request_slack_ticks=20, charge_ticks=0,
)


class Cells:
    """A stand-in for the shared table: a list of free cells with centres."""

    def __init__(self, free=((112, (7.5, 7.5)),), blobs=None):
        self.free = dict(free)
        self.blobs = blobs or {}

    def nearest(self, x, y, exclude=-1):
        cand = [(math.hypot(cx - x, cy - y), c) for c, (cx, cy) in self.free.items() if c != exclude]
        return min(cand)[1] if cand else -1

    def centre(self, cell):
        return self.free.get(cell) or ((cell % 15) + 0.5, (cell // 15) + 0.5)

    def free_count(self):
        return len(self.free)

    def blob_at(self, cell):
        return self.blobs.get(cell, -1)


def obs(x=7.5, y=3.0, battery=84.85, cells=None, tick=0, **kw):
    return Obs(tick=tick, x=x, y=y, battery=battery, cells=cells or Cells(), **kw)


def mem(state=State.DISPATCH, **kw):
    return Mem(id=kw.pop("id", 3), slot=(7.25, 0.5), state=state, **kw)


def msg(type_, sender, addressee=-1, tick=0, **payload):
    return Message(0, type_, sender, addressee, tick, tuple(payload.items()))


FULL = ((1, 200),)


# -- dispatch priorities (SPEC section 5) --
@pytest.mark.parametrize("case, m, o, expect", [
    ("battery too low for the nearest cell", mem(), obs(battery=5.0), State.RECHARGE),
    ("full, far from the sink, exchange point nearer", mem(buffer=FULL), obs(x=7.0, y=11.0), State.RECRUIT),
    ("full, near the sink", mem(buffer=FULL), obs(x=7.0, y=3.0), State.DEPOSIT),
    ("full, far, too little energy even for the exchange", mem(buffer=FULL),
     obs(x=7.0, y=11.0, battery=12.0), State.RECHARGE),
    ("full, far, battery low for anything", mem(buffer=FULL), obs(x=7.0, y=14.0, battery=5.0), State.RECHARGE),
    ("holding data, no cells left", mem(buffer=FULL), obs(cells=Cells(free=())), State.DEPOSIT),
    ("empty buffer, open request heard", mem(heard=(Request(7, 1, 1, 500),)), obs(), State.AVAILABLE),
    ("request heard but expired", mem(heard=(Request(7, 1, 1, 5),)), obs(tick=10), State.EXPLORE),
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


@pytest.mark.parametrize("strategy, expect", [(0, 5), (1, 9)])
def test_relayer_choice_by_strategy(strategy, expect):
    p = replace(P, strategy=strategy)
    apps = (Applicant(5, 80.0, 4.0), Applicant(9, 60.0, 1.0), Applicant(2, 70.0, 2.0))
    m = mem(State.RECRUIT, buffer=FULL, xp=1, request=3_000_000, applicants=apps, wake=100,
            goal=(7.5, 7.5))
    out, fx = decide(m, obs(tick=100, x=7.0, y=11.0), p)
    assert out.state == State.EXCHANGE and out.partner == expect
    accepts = [s for s in fx.send if s[0] == Msg.RELAY_ACCEPT]
    releases = sorted(s[1] for s in fx.send if s[0] == Msg.RELAY_RELEASE)
    assert accepts == [(Msg.RELAY_ACCEPT, expect, (("request", 3_000_000), ("xp", 1)))]
    assert releases == sorted(a.robot for a in apps if a.robot != expect)


@pytest.mark.parametrize("strategy", [0, 1])
def test_ties_go_to_the_lowest_id(strategy):
    p = replace(P, strategy=strategy)
    apps = (Applicant(8, 50.0, 2.0), Applicant(4, 50.0, 2.0))
    m = mem(State.RECRUIT, buffer=FULL, xp=1, request=1, applicants=apps, wake=100)
    out, _ = decide(m, obs(tick=100, x=7.0, y=11.0), p)
    assert out.partner == 4


def test_recruitment_timeout_without_applicants_deposits_itself():
    m = mem(State.RECRUIT, buffer=FULL, xp=1, request=1, wake=100, goal=(7.5, 7.5))
    assert decide(m, obs(tick=99, x=7.0, y=11.0), P)[0].state == State.RECRUIT
    out, _ = decide(m, obs(tick=100, x=7.0, y=11.0), P)
    assert out.state == State.DEPOSIT and out.goal == (6.5, 0.5)


def test_responses_are_collected_only_for_our_request():
    m = mem(State.RECRUIT, buffer=FULL, xp=1, request=11, wake=100)
    good = msg(Msg.AVAILABLE_RESPONSE, 6, 3, request=11, energy=50.0, dist=2.0)
    stale = msg(Msg.AVAILABLE_RESPONSE, 7, 3, request=10, energy=90.0, dist=1.0)
    out, _ = decide(m, obs(tick=20, inbox=(good, stale)), P)
    assert out.applicants == (Applicant(6, 50.0, 2.0),)


def test_decline_tries_the_next_applicant_then_deposits():
    m = mem(State.EXCHANGE, buffer=FULL, xp=1, request=1, partner=5,
            applicants=(Applicant(9, 40.0, 3.0),), deadline=2000, wake=2000)
    out, fx = decide(m, obs(tick=30, inbox=(msg(Msg.RELAY_DECLINE, 5, 3, request=1),)), P)
    assert out.state == State.EXCHANGE and out.partner == 9
    assert fx.send == [(Msg.RELAY_ACCEPT, 9, (("request", 1), ("xp", 1)))]
    out2, _ = decide(out, obs(tick=40, inbox=(msg(Msg.RELAY_DECLINE, 9, 3, request=1),)), P)
    assert out2.state == State.DEPOSIT and out2.buffer == FULL


def test_available_accepts_the_first_accept_and_declines_later_ones():
    m = mem(State.AVAILABLE, heard=(Request(1, 1, 0, 500), Request(2, 2, 2, 500)), answered=(1, 2))
    acc1 = msg(Msg.RELAY_ACCEPT, 1, 3, request=1, xp=0)
    acc2 = msg(Msg.RELAY_ACCEPT, 2, 3, request=2, xp=2)
    out, fx = decide(m, obs(tick=50, inbox=(acc1, acc2)), P)
    assert out.state == State.TO_EXCHANGE and out.partner == 1 and out.goal == (2.5, 7.5)
    assert fx.send == [(Msg.RELAY_DECLINE, 2, (("request", 2),))]
    assert out.deadline == 50 + P.rendezvous_ticks


def test_available_answers_with_energy_and_distance():
    m = mem()
    o = obs(x=7.5, y=5.5, inbox=(), battery=60.0)
    m = replace(m, state=State.EXPLORE, goal=(7.5, 7.5), cell=112)
    req = msg(Msg.RELAY_REQUEST, 1, -1, tick=0, request=1, xp=1)
    out, fx = decide(m, replace(o, inbox=(req,)), P)
    assert out.state == State.EXPLORE and out.heard[0].id == 1  # heard, but keeps exploring
    out2 = dispatch(out, replace(o, tick=5), P, Fx(), "sensed")
    assert out2.state == State.AVAILABLE


def test_available_goes_back_to_dispatch_when_requests_expire_or_are_released():
    m = mem(State.AVAILABLE, heard=(Request(1, 1, 0, 120),), answered=(1,), wake=120)
    out, _ = decide(m, obs(tick=60, inbox=(msg(Msg.RELAY_RELEASE, 1, 3, request=1),)), P)
    assert out.state == State.EXPLORE
    out2, _ = decide(m, obs(tick=120), P)
    assert out2.state == State.EXPLORE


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
