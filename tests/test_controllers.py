"""Controllers behind the seam: the example in examples/ and the bundled response-threshold one
are recorded, measured and replayed by the stock commands, and their metrics agree with the
simulator's own counters, as the thesis controller's do."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from helpers import tick_bytes

from swarmlog import SwarmlogError
from swarmlog.metrics import compute
from swarmlog.metrics.compute import TASKS
from swarmlog.recorder.reader import open_recording
from swarmlog.session import record
from swarmlog.sim import Simulation, load_config
from swarmlog.sim.controllers.thesis.relay import responds, uniform
from swarmlog.sim.core.controller import load_controller

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-c", "import swarmlog; swarmlog.main()"]
CONTROLLERS = {"example": ["--set", "controller=examples.greedy:Greedy"], "threshold": ["threshold"]}


def _cli(*args, cwd=ROOT):
    r = subprocess.run([*CLI, *args], cwd=cwd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, (args, r.stderr)
    return r.stdout


@pytest.mark.parametrize("which", sorted(CONTROLLERS))
def test_a_controller_is_recorded_measured_and_replayed_by_the_stock_commands(tmp_path, which):
    mcap, rrd, csv = tmp_path / "run.mcap", tmp_path / "run.rrd", tmp_path / "m.csv"
    spec = CONTROLLERS[which]
    scenario = spec if which == "threshold" else []
    sets = [] if which == "threshold" else spec
    out = _cli("record", *scenario, *sets, "--set", "robots.count=10", "-q", "-o", str(mcap))
    assert out.startswith("completed")
    info = _cli("info", str(mcap))
    assert ("greedy 1" if which == "example" else "threshold 0.1.0") in info
    _cli("metrics", str(mcap), "-o", str(csv))
    runs = pl.read_csv(csv)
    assert runs["outcome"][0] == "completed" and runs["units_deposited"][0] == 50
    assert runs["dead_robots"][0] == 0 and runs["units_lost"][0] == 0
    if which == "example":  # it gathers alone: nothing relayed, no message
        assert runs["deposits_relayer"][0] == 0 and runs["messages_sent"][0] == 0
    else:
        assert runs["deposits_relayer"][0] > 0 and runs["handoffs"][0] > 0
    assert "replayed" in _cli("replay", str(mcap), "-o", str(rrd)) and rrd.stat().st_size > 10_000


@pytest.mark.parametrize("spec, scenario", [("examples.greedy:Greedy", None), ("threshold", "threshold")])
def test_its_metrics_agree_with_the_simulators_counters(tmp_path, monkeypatch, spec, scenario):
    monkeypatch.chdir(ROOT)  # where examples/ is found
    cfg = load_config(scenario, [f"controller={spec}", "robots.count=12"], seed=2)
    res = record(cfg, tmp_path / "run.mcap")
    rec = open_recording(tmp_path / "run.mcap")
    m, c = compute(rec), res.counters
    r = m.per_robot
    assert r["deposits_gatherer"].to_list() == c.deposits_by_robot[:, 0].tolist()
    assert r["deposits_relayer"].to_list() == c.deposits_by_robot[:, 1].tolist()
    assert r["recharges"].to_list() == c.recharges.tolist()
    assert m.per_run["units_sensed"] == c.units_sensed and m.per_run["stuck_events"] == c.stuck
    assert m.per_run["dead_robots"] == c.dead and m.per_run["units_lost"] == c.units_lost
    tasks = load_controller(spec).vocabulary.states
    for task in TASKS:  # the file's meanings give the simulator's own state counts
        ticks = sum((c.state_ticks[:, k] for k, s in enumerate(tasks) if s.task == task),
                    np.zeros(len(c.distance), np.int64))
        assert np.array_equal(np.rint(r[f"time_{task}_s"].to_numpy() / cfg.run.dt), ticks), task
    np.testing.assert_allclose(r["distance"].to_numpy(), c.distance, rtol=1e-9, atol=0)


def test_response_thresholds_follow_the_fixed_threshold_law():
    from dataclasses import replace

    from swarmlog.sim.controllers.thesis.params import fsm_params
    p = fsm_params(load_config(None, []))
    for theta, s in ((1.0, 1), (1.0, 3), (2.0, 1), (0.5, 2)):
        q = replace(p, thresholds=(theta,))
        share = np.mean([responds(q, 0, s, k) for k in range(20_000)])
        assert share == pytest.approx(s * s / (s * s + theta * theta), abs=0.015), (theta, s)
    draws = [uniform(7, 3, k) for k in range(5000)]
    assert 0 <= min(draws) and max(draws) < 1 and abs(np.mean(draws) - 0.5) < 0.02
    assert uniform(7, 3, 11) == uniform(7, 3, 11) != uniform(8, 3, 11)


def _behaviour(cfg) -> list[str]:
    import hashlib
    return [hashlib.sha256(tick_bytes(o)).hexdigest() for o in Simulation(cfg).run()]


def test_a_threshold_near_zero_is_the_thesis_rule_and_a_huge_one_never_relays():
    # T(s) -> 1 for every s > 0 as theta -> 0: a robot volunteers whenever it can, as in the
    # thesis, so the run is the thesis's, tick for tick
    base = ["robots.count=10", "run.time_limit=200"]
    tiny = load_config("threshold", [*base, "threshold.thresholds=" + str([1e-9] * 10)], seed=1)
    thesis = load_config(None, base, seed=1)
    assert _behaviour(tiny) == _behaviour(thesis)
    never = load_config("threshold", ["robots.count=10", "threshold.thresholds=" + str([1e9] * 10)],
                        seed=1)
    sim = Simulation(never)
    for _ in sim.run():
        pass
    assert sim.outcome == "completed" and sim.counters.deposits["relayer"] == 0


def test_a_controller_that_cannot_load_is_one_line():
    for spec, says in (("nope", "not a bundled controller"), ("no.such.module:X", "cannot load it"),
                       ("swarmlog.sim:Config", "not a controller")):
        with pytest.raises(SwarmlogError, match=says):
            load_controller(spec)
    r = subprocess.run([*CLI, "record", "--set", "controller=no.such:Thing", "-o", "/tmp/x.mcap"],
                       capture_output=True, text=True)
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1
    assert "controller 'no.such:Thing': cannot load it" in r.stderr


def test_the_report_compares_the_controllers(tmp_path):
    from dataclasses import replace

    from swarmlog.metrics.report import report
    from swarmlog.sweep import load_experiment, sweep
    exp = load_experiment("controllers")
    assert len(exp.jobs()) == 180 and set(exp.axes["controller"]) == {"thesis", "threshold"}
    small = replace(exp, seeds=[0, 1], axes={**exp.axes, "energy.level": ["emin"], "robots.count": [10]})
    res = sweep(small, tmp_path / "runs", jobs=2)
    assert res.done == 4 and res.failed == 0
    md = report([tmp_path / "runs"], tmp_path / "rep", jobs=1).read_text()
    assert "## Thesis allocation vs response threshold (thesis vs threshold)" in md
    assert (tmp_path / "rep/controllers_emin.svg").stat().st_size > 1000
    assert "| emin | 10 | completion time (s), per run |" in md


def test_the_engines_observations_carry_every_field_in_its_place():
    # the engine builds observations as plain tuples of Obs's fields in order (tuple.__new__,
    # no __init__): each must be the Obs its fields make, each field of the kind its name
    # says (a field out of place would be read as another by a controller)
    from swarmlog.sim.core.controller import Obs
    sim = Simulation(load_config(None, ["robots.count=20"], seed=0))
    seen, decide = [], sim.controller.decide
    sim.controller.decide = lambda m, o, p: (seen.append(o), decide(m, o, p))[1]
    while sim.tick < 400:
        sim.step()
    assert len(seen) > 100 and any(o.inbox for o in seen) and any(o.arrived for o in seen)
    kinds = {"tick": int, "x": float, "y": float, "battery": float, "arrived": bool,
             "battery_low": bool, "inbox": tuple, "partner_dist": float, "handoff": str,
             "handoff_units": tuple, "stuck_giveup": bool, "charged": bool, "free_section": int,
             "chargers_active": int}
    for o in seen:  # made as a tuple in field order: each field holds what its name says
        assert type(o) is Obs and o == Obs(**o._asdict())
        assert all(type(getattr(o, f)) is t for f, t in kinds.items()), o
        assert o.cells is sim.cells and o.home is sim.home


def test_the_engines_transitions_and_events_are_the_records_their_fields_make():
    # the engine builds a tick's output with TickOutput.of (no __init__: it must carry every
    # field; its arrays do not compare as one value) and its transitions and events, named
    # tuples, with types.record (tuple.__new__): each must be of its class and
    # equal, and hash as, the one the constructor makes from its fields
    import dataclasses

    from swarmlog.sim.core.types import Event, TickOutput, Transition
    sim = Simulation(load_config(None, ["robots.count=20"], seed=0))
    outs = [sim.step() for _ in range(400)]
    assert all(set(vars(o)) == {f.name for f in dataclasses.fields(TickOutput)} for o in outs)
    trs = [t for o in outs for t in o.transitions]
    evs = [e for o in outs for e in o.events if e.kind.startswith("cell_")]
    assert len(trs) > 50 and {e.kind for e in evs} >= {"cell_claimed", "cell_visited"}
    for cls, objs in ((Transition, trs), (Event, evs)):
        for x in objs:
            made = cls(**x._asdict())
            assert type(x) is cls and len(x) == len(cls._fields)
            assert x == made and hash(x) == hash(made)


def test_the_thesis_views_are_the_records_their_fields_make():
    # ThesisController.view makes a View with types.record (no length check): after a run
    # that moved the robots through their tasks, each is a whole View, equal to the
    # constructor's, and the engine's arrays hold what it says
    from swarmlog.sim.core.controller import View
    sim = Simulation(load_config(None, ["robots.count=20"], seed=0))
    seen = set()
    while sim.tick < 600:
        sim.step()
        seen |= {v.state for v in sim.views}
    assert len(seen) >= 5
    for i, v in enumerate(sim.views):
        assert type(v) is View and len(v) == len(View._fields) and v == View(**v._asdict())
        assert type(v.state) is int and sim.robots.state[i] == v.state
        assert sim.robots.buffer_n[i] == len(v.units) and sim.robots.parked[i] == v.parked


def test_the_fsms_memories_are_the_records_their_fields_make():
    # the thesis FSM makes each new memory (a named tuple) as a copy of the old one's fields
    # with its changes (memory.replace: its fields as a list, the changes written in): after
    # a run that moved every robot through its tasks, each memory equals, and hashes as, the
    # one the constructor makes from its fields, its copy with changes is the one _replace
    # makes, and a change to a field a memory does not have is refused
    from swarmlog.sim.controllers.thesis.memory import Mem, replace
    sim = Simulation(load_config(None, ["robots.count=20"], seed=0))
    for _ in range(1500):
        sim.step()
    assert len({int(m.state) for m in sim.mems}) > 1 and any(m.buffer for m in sim.mems)
    for m in sim.mems:
        fresh = Mem(**m._asdict())
        assert type(m) is Mem and len(m) == len(Mem._fields)
        assert m == fresh and hash(m) == hash(fresh)
        moved = replace(m, wake=m.wake + 7, goal=(1.0, 2.0))
        assert type(moved) is Mem and moved == m._replace(wake=m.wake + 7, goal=(1.0, 2.0))
        assert m == fresh  # the old memory is untouched
    with pytest.raises(TypeError, match="not_a_field"):
        replace(sim.mems[0], not_a_field=1)
