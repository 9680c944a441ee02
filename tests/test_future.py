"""The thesis's future work (section 5.3), each a scenario option off by default: variable
buffers with multi-gatherer collection, dynamic exchange points, data-loss recovery. FSM
tables first (pure decisions), then whole runs."""

from pathlib import Path

import numpy as np
import pytest
from helpers import check_invariants, run_all
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from test_fsm import FULL, Cells, P, mem, msg, obs, recruiting, sends

from swarmlog.sim import Simulation, load_config
from swarmlog.sim.controllers.thesis.dispatch import Applicant, Request, decide, dispatch
from swarmlog.sim.controllers.thesis.dispatch import Effects as Fx
from swarmlog.sim.controllers.thesis.memory import replace  # memories are named tuples
from swarmlog.sim.controllers.thesis.vocabulary import Msg, State

ROOT = Path(__file__).resolve().parents[1]
P4 = replace(P, buffer_capacity=4)
PM = replace(P4, multi_collect=True)
THREE = ((0, 200), (1, 201), (2, 202))


# -- 1. variable buffers -----------------------------------------------------------------------
def test_a_gatherer_chooses_only_a_relayer_that_can_carry_all_of_its_data():
    apps = (Applicant(5, 80.0, 1.0, room=2), Applicant(9, 60.0, 3.0))  # 5 holds 2 of 4 already
    out, fx = decide(recruiting(buffer=THREE, applicants=apps), obs(tick=100, x=7.0, y=11.0), PM)
    assert out.partner == 9 and sends(fx, Msg.RELAY_ACCEPT) == [9]  # 5 is nearer but has no room
    assert sends(fx, Msg.RELAY_RELEASE) == [5]


def test_the_request_says_the_units_and_a_holding_relayer_its_room_only_with_multi_collect():
    far = obs(x=7.0, y=11.0)
    for p, units in ((P4, None), (PM, 2)):
        fx = Fx()
        dispatch(mem(buffer=THREE[:2]), replace(far, cells=Cells(free=())), p, fx, "t")
        req = dict(fx.send[0][2])
        assert fx.send[0][0] == Msg.RELAY_REQUEST and req.get("units") == units
    holding = mem(State.AVAILABLE, buffer=((0, 7),), relayed=True,
                  heard=(Request(1, 1, 1, 100, 200, units=2),))
    _, fx = decide(holding, obs(tick=10, inbox=()), PM)
    assert dict(fx.send[0][2])["room"] == 3


def test_multi_collect_serves_a_second_gatherer_then_deposits_everything_as_relayer():
    r = mem(State.TO_EXCHANGE, partner=1, xp=1, request=1, deadline=1200, wake=1200,
            buffer=THREE[:2], heard=(Request(2, 8, 1, 100, 200, units=1),))
    moved = obs(tick=30, x=7.5, y=7.5, handoff="in", handoff_units=THREE[:2])
    # without the key the relayer heads for the sink at once
    assert decide(r, moved, P4)[0].state == State.RELAY
    out, fx = decide(r, moved, PM)  # room for 2 more and a request for 1 it can serve
    assert out.state == State.AVAILABLE and out.relayed and out.buffer == THREE[:2]
    assert fx.transitions[-1][1:] == (State.AVAILABLE, "collect_more")
    assert sends(fx, Msg.AVAILABLE_RESPONSE) == [8]
    acc = msg(Msg.RELAY_ACCEPT, 8, 3, request=2, xp=1)
    out2, fx2 = decide(out, obs(tick=120, x=7.5, y=7.5, inbox=(acc,)), PM)
    assert out2.state == State.TO_EXCHANGE and out2.partner == 8 and out2.buffer == THREE[:2]
    got = obs(tick=150, x=7.5, y=7.5, handoff="in", handoff_units=((2, 202),))
    out3, _ = decide(replace(out2, buffer=THREE), got, PM)
    assert out3.state == State.RELAY and out3.goal == (6.5, 0.5)  # nothing left it can serve
    out4, fx4 = decide(out3, obs(tick=400, x=6.5, y=0.6, arrived=True), PM)
    assert fx4.deposit == THREE and fx4.deposit_role == "relayer" and out4.buffer == ()


def test_a_collecting_relayer_deposits_once_no_request_it_can_serve_is_left():
    holding = mem(State.AVAILABLE, buffer=((0, 7),), relayed=True, answered=(1,),
                  heard=(Request(1, 1, 1, 100, 200, units=2),))
    assert decide(holding, obs(tick=150), PM)[0].state == State.AVAILABLE  # on standby
    out, fx = decide(holding, obs(tick=200), PM)  # the standby is over
    assert out.state == State.RELAY and fx.transitions[-1][2] == "collected"
    big = replace(holding, heard=(Request(1, 1, 1, 100, 200, units=4),), answered=())
    assert decide(big, obs(tick=50), PM)[0].state == State.RELAY  # 4 units do not fit in 3


# -- 3. dynamic exchange points ----------------------------------------------------------------
@pytest.fixture(scope="module")
def table():
    return Simulation(load_config(None, [], seed=0)).cells  # the real shared table, all free


PD = replace(P, exchange_dynamic=True)


def test_a_dynamic_exchange_point_lies_between_the_gatherer_and_the_sink(table):
    fx = Fx()
    out = dispatch(mem(buffer=((1, 200),)), obs(x=7.0, y=11.0, cells=table), PD, fx, "t")
    # halfway from (7, 11) to the sink (6.5, 0.5) is (6.75, 5.75): that cell's centre
    assert out.state == State.RECRUIT and out.xp == -1 and out.xp_at == (6.5, 5.5)
    req = dict(fx.send[0][2])
    assert (req["xp"], req["xp_x"], req["xp_y"]) == (-1, 6.5, 5.5)
    assert [(e.kind, e.get("x"), e.get("y")) for e in fx.events] == [("exchange_point", 6.5, 5.5)]
    # another open request's point is avoided: the next cell at least 1 m from it
    other = Request(9, 1, -1, 500, 600, at=(6.5, 5.5))
    out2 = dispatch(mem(buffer=((1, 200),), heard=(other,)), obs(x=7.0, y=11.0, cells=table),
                    PD, Fx(), "t")
    assert np.hypot(out2.xp_at[0] - 6.5, out2.xp_at[1] - 5.5) >= 1.0


def test_the_accept_tells_the_relayer_where_and_both_drive_there():
    g = recruiting(xp=-1, xp_at=(6.5, 5.5))
    out, fx = decide(g, obs(tick=100, x=7.0, y=11.0), PD)
    acc = fx.send[0]
    assert acc[0] == Msg.RELAY_ACCEPT and dict(acc[2])["xp_x"] == 6.5 and dict(acc[2])["xp_y"] == 5.5
    conf = msg(Msg.RELAY_CONFIRM, out.partner, 3, request=g.request)
    assert decide(out, obs(tick=105, x=7.0, y=11.0, inbox=(conf,)), PD)[0].goal == (6.5, 5.5)
    heard = (Request(g.request, 3, -1, 100, 200, at=(6.5, 5.5)),)
    r = mem(State.AVAILABLE, id=9, heard=heard, answered=(g.request,), wake=10)
    accept = msg(Msg.RELAY_ACCEPT, 3, 9, request=g.request, xp=-1, xp_x=6.5, xp_y=5.5)
    r2, _ = decide(r, obs(tick=110, inbox=(accept,)), PD)
    assert r2.state == State.TO_EXCHANGE and r2.goal == (6.5, 5.5) and r2.xp_at == (6.5, 5.5)


@settings(max_examples=200, deadline=None)
@given(x=st.floats(0.0, 15.0), y=st.floats(0.0, 15.0))
def test_hand_off_cells_keep_clear_of_stations_and_parked_robots(table, x, y):
    cell = table.handoff_cell(x, y)
    assert cell >= 0
    cx, cy = table.centre(cell)
    assert np.hypot(*(table.stations - (cx, cy)).T).min() >= 2.5
    assert np.hypot(*(table.homes - (cx, cy)).T).min() >= 1.0


# -- 4. data-loss recovery ---------------------------------------------------------------------
DRAINS = ("faults=[{robot=3,kind='drain',start=20.0,factor=40.0},"
          "{robot=7,kind='drain',start=60.0,factor=40.0},{robot=11,kind='drain',start=100.0,factor=40.0}]")


def test_a_dead_robots_units_are_noticed_after_the_lease_and_recovered():
    off, outs_off = run_all([DRAINS], seed=0)
    on, outs = run_all([DRAINS, "recovery.enabled=true"], seed=0)
    for sim, o in ((off, outs_off), (on, outs)):
        check_invariants(sim, o)
        assert sim.outcome == "completed" and sim.counters.dead == 3
    lost = [(o.tick, e.robot, e.get("cell")) for o in outs for e in o.events if e.kind == "data_lost"]
    noticed = [(o.tick, e.robot, e.get("cell")) for o in outs for e in o.events
               if e.kind == "loss_noticed"]
    assert lost and len(noticed) == len(lost)
    lease = round(on.cfg.recovery.lease / on.dt)
    assert [(t + lease, r, c) for t, r, c in lost] == noticed  # from the lapsed lease, not before
    assert len(on.deposited) == 50 and len(off.deposited) == 50 - len(lost)
    assert not any(e.kind == "loss_noticed" for o in outs_off for e in o.events)


# -- 2. energy robots (Task C) -----------------------------------------------------------------
PC = replace(P, chargers=1, sections=(((7.5, 4.5), (7.5, 12.0)),), store_capacity=169.7,
             refill_below=0.25, energy_rate=5.0, energy_range=0.6, energy_wait_ticks=100,
             energy_serve_ticks=600)


def test_a_robot_running_low_asks_for_energy_where_energy_robots_serve_else_goes_to_the_dock():
    m = mem(State.EXPLORE, goal=(7.5, 14.5), cell=217)
    low = obs(x=7.5, y=10.0, battery=20.0, battery_low=True)
    assert decide(m, low, PC)[0].state == State.RECHARGE  # nobody serves a section yet
    out, fx = decide(m, replace(low, chargers_active=1), PC)
    assert out.state == State.WAIT_ENERGY and out.goal is None and out.wake == 100
    assert fx.release == 217  # its cell goes back to the table
    # near the dock (under 5 m), or in a station's approach, it drives to the dock instead
    near = replace(low, chargers_active=1, x=8.5, y=4.0)
    assert decide(replace(m, goal=(8.5, 9.0)), near, PC)[0].state == State.RECHARGE
    assert fx.send[0][0] == Msg.ENERGY_REQUEST and dict(fx.send[0][2]) == {
        "request": 3_000_000, "x": 7.5, "y": 10.0, "need": PC.capacity - 20.0, "until": 100}
    # the first offer is taken, a second released; no offer in time: the dock
    offer = msg(Msg.ENERGY_OFFER, 19, 3, request=3_000_000, dist=2.0)
    other = msg(Msg.ENERGY_OFFER, 18, 3, request=3_000_000, dist=1.0)
    taken, fx2 = decide(out, obs(tick=5, x=7.5, y=10.0, battery=20.0, inbox=(offer, other)), PC)
    assert taken.partner == 19 and sends(fx2, Msg.ENERGY_ACCEPT) == [19]
    assert sends(fx2, Msg.ENERGY_RELEASE) == [18] and taken.wake == 5 + PC.energy_serve_ticks
    late, fx3 = decide(taken, obs(tick=605, x=7.5, y=10.0, battery=20.0), PC)
    assert late.state == State.RECHARGE and sends(fx3, Msg.ENERGY_RELEASE) == [19]
    assert decide(out, obs(tick=100, battery=20.0), PC)[0].state == State.RECHARGE
    # topped up: back to work (holding data: to the sink first)
    assert decide(taken, obs(tick=50, charged=True), PC)[0].state == State.EXPLORE
    assert decide(replace(taken, buffer=FULL), obs(tick=50, charged=True), PC)[0].state == State.DEPOSIT


def test_an_energy_robot_offers_serves_gives_and_goes_back_to_patrol_or_refills():
    c = mem(State.PATROL, id=19, section=0, store=169.7, goal=(7.5, 12.0))
    req = msg(Msg.ENERGY_REQUEST, 3, -1, request=7, x=7.5, y=10.0, need=60.0, until=100)
    off, fx = decide(c, obs(x=7.5, y=6.0, inbox=(req,)), PC)
    assert off.state == State.PATROL and off.phase == "offer" and off.give == 60.0
    assert fx.send == [(Msg.ENERGY_OFFER, 3, (("request", 7), ("dist", 4.0)))]
    req2 = msg(Msg.ENERGY_REQUEST, 4, -1, request=8, x=7.0, y=9.0, need=30.0, until=100)
    assert decide(off, obs(tick=1, inbox=(req2,)), PC)[1].send == []  # one offer at a time
    acc = msg(Msg.ENERGY_ACCEPT, 3, 19, request=7)
    go, _ = decide(off, obs(tick=3, x=7.5, y=6.0, inbox=(acc,)), PC)
    assert go.state == State.SERVE and go.goal == (7.5, 10.0) and go.partner == 3
    at, _ = decide(go, obs(tick=40, x=7.5, y=9.5, arrived=True), PC)
    assert at.state == State.GIVE_ENERGY and at.wake == 40 + 120  # 60 units at 5 per second
    done, fx2 = decide(at, obs(tick=160, x=7.5, y=9.5), PC)
    assert fx2.give == (3, 60.0) and done.state == State.PATROL and done.store == 169.7 - 60.0
    # a store below a quarter: to the dock, where store and battery fill up
    drained, _ = decide(replace(at, store=70.0), obs(tick=160, x=7.5, y=9.5), PC)
    assert drained.state == State.REFILL and drained.store == 10.0
    full, fx3 = decide(drained, obs(tick=400, x=8.5, y=0.6, arrived=True, battery=30.0), PC)
    assert fx3.recharge and full.state == State.PATROL and full.store == 169.7
    # an unanswered offer lapses; an energy robot low itself refills and releases its client
    lapsed, _ = decide(off, obs(tick=PC.confirm_ticks, x=7.5, y=6.0), PC)
    assert lapsed.phase == "" and lapsed.partner == -1
    low, fx4 = decide(go, obs(tick=10, x=7.5, y=8.0, battery=3.0, battery_low=True), PC)
    assert low.state == State.REFILL and sends(fx4, Msg.ENERGY_RELEASE) == [3]


def test_energy_robots_terminate_with_the_swarm_and_dynamic_ones_take_a_free_section():
    c = mem(State.PATROL, id=19, section=0, store=100.0, goal=(7.5, 12.0))
    done, fx = decide(c, obs(x=7.5, y=12.0, arrived=True, cells=Cells(free=())), PC)
    assert done.state == State.TERMINATE and done.section == -1 and fx.section_release == 0
    dock = mem(State.RECHARGE, goal=(8.5, 0.5))
    at_dock = obs(x=8.5, y=0.6, arrived=True, battery=10.0, free_section=0)
    assert decide(dock, at_dock, PC)[0].state == State.EXPLORE  # fixed mode: stays a gatherer
    became, fx2 = decide(dock, at_dock, replace(PC, chargers_dynamic=True))
    assert became.state == State.PATROL and became.section == 0 and fx2.section_claim == 0
    assert became.store == PC.store_capacity
    busy = decide(replace(dock, buffer=FULL), at_dock, replace(PC, chargers_dynamic=True))[0]
    assert busy.state == State.DEPOSIT and busy.section == -1  # data first


# -- every extension over whole runs -----------------------------------------------------------
EXTENSIONS = {
    "buffers": ["robots.buffer_capacity=4", "task.multi_collect=true"],
    "exchange": ["task.exchange='dynamic'"],
    "recovery": ["recovery.enabled=true", DRAINS],
    "chargers": ["chargers.count=2"],
    "chargers_dynamic": ["chargers.count=2", "chargers.mode='dynamic'"],
}


@pytest.mark.parametrize("ext", sorted(EXTENSIONS))
@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow,
          HealthCheck.function_scoped_fixture], derandomize=True, phases=[Phase.generate])
@given(n=st.integers(12, 30), energy=st.sampled_from(["emin", "2emin", "emax"]),
       strategy=st.sampled_from([0, 1]), seed=st.integers(0, 2**16))
def test_each_extension_keeps_the_run_invariants(ext, n, energy, strategy, seed):
    sim, outs = run_all([f"robots.count={n}", f"energy.level='{energy}'",
                         f"task.strategy={strategy}", *EXTENSIONS[ext]], seed=seed)
    check_invariants(sim, outs)
    assert sim.outcome == "completed", f"ended as {sim.outcome}"
    assert sim.counters.dead == (3 if ext == "recovery" else 0)


# -- the replay shows them ---------------------------------------------------------------------
def test_the_replay_draws_energy_robots_transfers_dynamic_points_and_recovered_blobs(tmp_path):
    from test_replay import read_rrd

    from swarmlog.palette import TASK_COLOURS
    from swarmlog.recorder.reader import event_rows, open_recording
    from swarmlog.replay import replay
    from swarmlog.session import record

    path = tmp_path / "future.mcap"
    record(load_config(None, ["energy.level='emin'", "chargers.count=2", "task.exchange='dynamic'",
                              "recovery.enabled=true", DRAINS], seed=0), path)
    rec = open_recording(path)
    ev = rec.events()
    xps = event_rows(ev, "exchange_point")
    given = event_rows(ev, "energy_transferred")
    noticed = event_rows(ev, "loss_noticed")
    assert xps and given and noticed
    replay(path, save=tmp_path / "future.rrd")
    rrd = read_rrd(tmp_path / "future.rrd")
    assert "/world/exchange_points" not in static_entities(tmp_path / "future.rrd")  # no fixed ones
    # every chosen point, from its request on; the last snapshot holds them all
    ticks, snaps = rrd["/world/exchange_points"]["Points2D:positions"]
    assert sorted(ticks) == sorted({t for t, _, _ in xps})
    last = snaps[int(np.argmax(ticks))]
    assert sorted(map(tuple, np.round(last, 4).tolist())) == sorted(
        (round(d["x"], 4), round(d["y"], 4)) for _, _, d in xps)
    # one arrow per transfer, from the energy robot to the robot it charged
    t_arrows, origins = rrd["/world/energy_transfers"]["Arrows2D:origins"]
    _, vectors = rrd["/world/energy_transfers"]["Arrows2D:vectors"]
    flat = [(t, o, v) for t, os_, vs in zip(t_arrows, origins, vectors, strict=True)
            for o, v in zip(os_, vs, strict=True)]
    assert [t for t, _, _ in flat] == [t for t, _, _ in given]
    for (_, _, d), (_, o, v) in zip(given, flat, strict=True):
        assert np.allclose(o, (d["x"], d["y"]), atol=1e-5)
        assert np.allclose(np.add(o, v), (d["to_x"], d["to_y"]), atol=1e-4)
    # the energy robots (the last two) are drawn in the energy task's colour while patrolling
    a = rec.robot_arrays()
    patrol = rec.state_names.index("patrol")
    rows = np.flatnonzero(a["state"][:, 19] == patrol)
    t_col, colours = rrd["/world/robots/19"]["Points2D:colors"]
    by_tick = {t: c[0] for t, c in zip(t_col, colours, strict=True)}
    want = pack_rgba_one(TASK_COLOURS["energy"])
    assert rows.size and all(by_tick[int(a["tick"][r])] == want for r in rows)
    # a lost unit's blob is drawn again once the loss is noticed
    t_blobs, blob_snaps = rrd["/world/blobs"]["Points2D:positions"]
    count = dict(zip(t_blobs, (len(b) for b in blob_snaps), strict=True))
    for t, _, _ in noticed:
        before = max(u for u in count if u < t)
        assert count[t] == count[before] + 1


def static_entities(path) -> set[str]:
    import rerun.chunk as rrc
    return {ch.entity_path for ch in rrc.RrdReader(path).stream().to_chunks() if ch.is_static}


def pack_rgba_one(rgb) -> int:
    return (rgb[0] << 24) | (rgb[1] << 16) | (rgb[2] << 8) | 255


# -- the metrics of each extension, from the log alone ------------------------------------------
def test_future_work_metrics_from_the_log_agree_with_the_simulator(tmp_path):
    from swarmlog.metrics import compute
    from swarmlog.recorder.reader import open_recording
    from swarmlog.session import record

    cfg = load_config(None, ["energy.level='emin'", "chargers.count=2", "recovery.enabled=true",
                             DRAINS, "robots.buffer_capacity=2", "task.multi_collect=true"], seed=0)
    path = tmp_path / "m.mcap"
    record(cfg, path)
    sim = Simulation(cfg)
    outs = list(sim.run())
    m = compute(open_recording(path))
    r, robots = m.per_run, m.per_robot
    events = [(o.tick, e) for o in outs for e in o.events]
    lost = [e for _, e in events if e.kind == "data_lost"]
    assert lost and r["units_lost"] == len(lost) == r["units_recovered"]
    assert r["notice_time_s"] == cfg.recovery.lease
    assert r["energy_transfers"] == sum(1 for _, e in events if e.kind == "energy_transferred") > 0
    assert r["energy_delivered"] == pytest.approx(sim.counters.energy_given, rel=1e-9)
    assert robots["energy_given"].sum() == pytest.approx(robots["energy_received"].sum())
    assert r["energy_robots"] == 2 and robots["energy_robot"].to_list()[-2:] == [True, True]
    assert r["dock_visits_energy_robots"] + r["dock_visits_others"] == int(sim.counters.recharges.sum())
    moved = [e.get("units") for _, e in events if e.kind == "data_transferred"]
    assert r["units_per_handoff"] == pytest.approx(np.mean(moved))
    trips = [e.get("units") for _, e in events if e.kind == "deposit" and e.get("role") == "relayer"]
    assert r["units_per_deposit_relayer"] == pytest.approx(np.mean(trips))


def test_energy_release_from_either_side_undoes_the_deal():
    rel = msg(Msg.ENERGY_RELEASE, 19, 3, request=3_000_000)
    waiting = mem(State.WAIT_ENERGY, request=3_000_000, partner=19, phase="serving", wake=600)
    out, _ = decide(waiting, obs(tick=50, inbox=(rel,)), PC)
    assert out.state == State.WAIT_ENERGY and out.partner == -1  # may take another offer
    offer = msg(Msg.ENERGY_OFFER, 18, 3, request=3_000_000, dist=1.0)
    assert decide(out, obs(tick=51, inbox=(offer,)), PC)[0].partner == 18
    going = mem(State.SERVE, id=19, section=0, store=100.0, partner=3, request=7,
                goal=(7.5, 10.0), wake=600)
    back, _ = decide(going, obs(tick=60, x=7.5, y=8.0, inbox=(msg(Msg.ENERGY_RELEASE, 3, 19, request=7),)), PC)
    assert back.state == State.PATROL and back.partner == -1
    other = msg(Msg.ENERGY_RELEASE, 4, 19, request=8)  # not its client: ignored
    assert decide(going, obs(tick=60, x=7.5, y=8.0, inbox=(other,)), PC)[0].state == State.SERVE


def _behaviour(overrides: list[str], seed: int) -> list[str]:
    """Per tick: poses, battery, buffers, states, transitions and events (not message payloads:
    multi_collect's requests carry the units even where nobody can use them)."""
    import hashlib

    from helpers import tick_bytes
    sim = Simulation(load_config(None, overrides, seed=seed))
    out = []
    for o in sim.run():
        o = replace(o, messages=())
        out.append(hashlib.sha256(tick_bytes(o)).hexdigest())
    return out


def test_an_extension_that_cannot_act_changes_nothing():
    base = _behaviour([], seed=4)
    # no energy robot to become one; a buffer of 1 leaves a relayer no room to collect more
    assert _behaviour(["chargers.mode='dynamic'"], seed=4) == base
    assert _behaviour(["task.multi_collect=true"], seed=4) == base
    assert _behaviour(["recovery.enabled=true"], seed=4) == base  # nobody dies: nothing lapses
    assert _behaviour(["task.exchange='dynamic'"], seed=4) != base  # this one does act


def test_info_names_the_extensions_a_recording_has_on(tmp_path):
    from swarmlog.recorder.info import render, summarize
    from swarmlog.recorder.reader import open_recording
    from swarmlog.session import record
    on, off = tmp_path / "on.mcap", tmp_path / "off.mcap"
    record(load_config(None, ["robots.count=6", "robots.buffer_capacity=2", "chargers.count=1",
                              "task.exchange='dynamic'", "run.time_limit=20.0"], seed=0), on)
    record(load_config(None, ["robots.count=6", "run.time_limit=20.0"], seed=0), off)
    s = summarize(open_recording(on))
    assert s["future_work"] == ["buffer 2", "1 energy robots (fixed)", "dynamic exchange points"]
    assert "extensions:  buffer 2, 1 energy robots (fixed), dynamic exchange points" in render(s)
    s_off = summarize(open_recording(off))
    assert s_off["future_work"] == [] and "extensions:" not in render(s_off)


def test_energy_robots_at_scale_lose_nobody_in_the_dock_crowds():
    # robots that ran low after a deposit stopped to wait in the sink's approach and walled the
    # dock off; two died there (scaled world, N = 238, E_min) before worth_asking
    sim, outs = run_all(["robots.count=238", "energy.level='emin'", "task.strategy=1",
                         "chargers.count=4"], seed=653, path=ROOT / "data/scenarios/scaled.toml")
    check_invariants(sim, outs)
    assert sim.outcome == "completed" and sim.counters.dead == 0
