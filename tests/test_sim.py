"""The whole simulation: determinism, invariants over random configs, the thesis settings."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import check_invariants, run_all, run_digests
from hypothesis import HealthCheck, Phase, example, given, settings
from hypothesis import strategies as st

from swarmlog.sim import Simulation, load_config
from swarmlog.sim.controllers.thesis.vocabulary import State

ROOT = Path(__file__).resolve().parents[1]


def first_difference(a: list[str], b: list[str]) -> str | None:
    for t, (x, y) in enumerate(zip(a, b, strict=False)):
        if x != y:
            return f"tick {t} differs"
    if len(a) != len(b):
        return f"lengths differ: {len(a)} vs {len(b)} ticks"
    return None


def test_same_seed_same_output_in_one_process():
    a = run_digests(["robots.count=12"], seed=4)
    b = run_digests(["robots.count=12"], seed=4)
    assert first_difference(a, b) is None, first_difference(a, b)


def test_other_seed_other_output():
    a = run_digests(["robots.count=12"], seed=4, max_ticks=50)
    b = run_digests(["robots.count=12"], seed=5, max_ticks=50)
    assert a != b


def test_same_seed_same_output_across_processes():
    code = ("import json,sys; sys.path.insert(0, 'tests'); from helpers import run_digests; "
            "print(json.dumps(run_digests(['robots.count=12', 'comm.loss=0.1'], seed=7)))")
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         check=True)
    theirs = json.loads(res.stdout)
    ours = run_digests(["robots.count=12", "comm.loss=0.1"], seed=7)
    assert first_difference(ours, theirs) is None, first_difference(ours, theirs)


def test_loss_stream_does_not_move_the_world():
    a = Simulation(load_config(None, ["comm.loss=0.0"], seed=3)).world
    b = Simulation(load_config(None, ["comm.loss=0.3"], seed=3)).world
    assert np.array_equal(a.blob_xy, b.blob_xy) and np.array_equal(a.blob_colour, b.blob_colour)


@settings(max_examples=14, deadline=None, suppress_health_check=[HealthCheck.too_slow],
          derandomize=True, phases=[Phase.explicit, Phase.generate])
@given(n=st.integers(1, 30), energy=st.sampled_from(["emin", "2emin", "emax"]),
       timeout=st.sampled_from(["tmin", "2tmin", "tmax"]), strategy=st.sampled_from([0, 1]),
       comm=st.floats(1.0, 30.0), loss=st.floats(0.0, 0.3), seed=st.integers(0, 2**16))
@example(n=1, energy="emin", timeout="tmin", strategy=0, comm=1.0, loss=0.0, seed=0)
@example(n=30, energy="emin", timeout="tmax", strategy=1, comm=30.0, loss=0.3, seed=1)
def test_invariants_over_random_configs(n, energy, timeout, strategy, comm, loss, seed):
    sim, outs = run_all([f"robots.count={n}", f"energy.level='{energy}'",
                         f"task.timeout='{timeout}'", f"task.strategy={strategy}",
                         f"comm.range={comm}", f"comm.loss={loss}"], seed=seed)
    check_invariants(sim, outs)
    assert sim.counters.dead == 0, "a robot died under a default energy level"
    if n >= 6:  # fewer robots cannot cover 225 cells and carry 50 units within 3600 s
        assert sim.outcome == "completed", f"ended as {sim.outcome}"


@pytest.mark.parametrize("seed", range(10))
def test_thesis_default_completes(seed):
    sim, outs = run_all([], seed=seed)
    check_invariants(sim, outs)
    assert sim.outcome == "completed" and sim.counters.dead == 0
    assert sim.counters.deposits["gatherer"] + sim.counters.deposits["relayer"] == 50


@pytest.mark.parametrize("seed", range(10))
def test_hardest_energy_at_n10_completes(seed):
    sim, outs = run_all(["energy.level='emin'", "robots.count=10"], seed=seed)
    check_invariants(sim, outs)
    assert sim.outcome == "completed" and sim.counters.dead == 0


def test_a_robot_that_dies_loses_its_data_and_the_log_says_so():
    # a battery drained 40x faster than the model kills robot 0; what it held is reported lost
    sim, outs = run_all(["robots.count=6", "faults=[{robot=0, kind='drain', factor=40.0}]"], seed=1)
    kinds = [e.kind for o in outs for e in o.events if e.robot == 0]
    assert "fault" in kinds and "robot_dead" in kinds
    assert sim.state[0] == State.DEAD and outs[-1].battery[0] == 0.0
    lost = [e for o in outs for e in o.events if e.kind == "data_lost"]
    assert sim.counters.units_lost == len(lost)
    check_invariants(sim, outs)


@pytest.mark.parametrize("n", [20, 50, 1000, 10000])
def test_scaled_world_keeps_the_thesis_load_per_station(n):
    cfg = load_config(ROOT / "data/scenarios/scaled.toml", [f"robots.count={n}"], seed=0)
    k = max(1, round((n / 20) ** 0.5))  # tiles per side: about 20 robots a tile
    assert cfg.arena.tiles == k and cfg.arena.side == 15.0 * k and cfg.arena.tile == 15.0
    assert len(cfg.world.sinks) == len(cfg.world.docks) == k * k
    assert len(cfg.world.exchange_points) == 3 * k * k and cfg.world.blobs == 50 * k * k
    assert 10 <= n / len(cfg.world.sinks) <= 25  # the thesis grid's N = 10-20 a sink
    thesis = load_config(None, [])
    tile_sinks = {(x % 15.0, y % 15.0) for x, y in cfg.world.sinks}
    assert tile_sinks == {tuple(p) for p in thesis.world.sinks}  # the thesis's own layout
    assert cfg.task.far_threshold == 7.5 and cfg.derived.energy_capacity == thesis.derived.energy_capacity


def test_scaled_preset_builds_its_world():
    cfg = load_config(ROOT / "data/scenarios/scaled.toml", ["robots.count=1000"], seed=0)
    sim = Simulation(cfg)
    assert len(sim.world.slots) == 1000
    d = np.hypot(*(sim.world.slots[:, None, :] - sim.world.slots[None, :, :]).transpose(2, 0, 1))
    assert d[np.triu_indices(1000, 1)].min() >= cfg.robots.slot_spacing - 1e-9
    for _ in range(20):
        sim.step()


@pytest.mark.parametrize("scenario, count, keep", [(None, 20, 30), (None, 20, 200),
                                                   ("scaled.toml", 1000, 30),
                                                   ("scaled.toml", 2000, 5000)])
def test_nearest_cell_index_matches_brute_force(scenario, count, keep):
    # every world searches through the blocks, the thesis's 15 x 15 cells too
    from swarmlog.sim.world.cells import CellTable
    path = ROOT / "data/scenarios" / scenario if scenario else None
    cfg = load_config(path, [f"robots.count={count}"], seed=0)
    sim = Simulation(cfg)
    table = CellTable(sim.world)
    rng = np.random.default_rng(keep)
    for cell in rng.choice(table.n, size=table.n - keep, replace=False):
        table.visit(int(cell))
    # anywhere, and on the blocks' edges and corners (where the search's rings of blocks
    # around the point's own block meet, a hair either side included)
    w = table.block_width
    edges = [(w * rng.integers(0, table.side_blocks + 1) + rng.choice([0.0, 1e-12, -1e-12]),
              w * rng.integers(0, table.side_blocks + 1) + rng.choice([0.0, 1e-12, -1e-12]))
             for _ in range(50)]
    for x, y in [tuple(rng.uniform(0, sim.world.side, 2)) for _ in range(50)] + edges:
        ids = np.flatnonzero(table.free)
        d2 = (table.cx[ids] - x) ** 2 + (table.cy[ids] - y) ** 2
        assert table.nearest(x, y) == ids[np.argmin(d2)]


def test_home_slots_fill_from_the_wall_out_and_never_behind_a_parked_robot():
    from swarmlog.sim.world.cells import HomeSlots
    cfg = load_config(None, ["robots.count=30"], seed=0)
    slots = Simulation(cfg).world.slots
    home = HomeSlots(slots, cfg.robots.slot_spacing)
    order = []
    for _ in range(len(slots)):
        s = home.choose()
        # nobody parked farther from the wall in its column
        x, y = slots[s]
        taken = slots[home.taken]
        assert not np.any((np.abs(taken[:, 0] - x) < 0.3) & (taken[:, 1] > y))
        home.claim(s)
        order.append(s)
    assert sorted(order) == list(range(len(slots))) and home.choose() == -1
    assert [slots[s][1] for s in order[:10]] == [cfg.robots.slot_first_row_y] * 10  # wall row first
    home.release(order[3])  # a hole in the first row, behind the others: offered only as the last
    assert home.choose() == order[3]  # resort, with every other slot taken
    home.release(order[-1])  # a free slot in the outermost row goes first
    assert home.choose() == order[-1]


def _home_choice(h, x, y):
    """HomeSlots.choose's rule in numpy (the compiled search must give the same slot): the
    nearest block with a free slot (ties: lowest block), its first free slot in start order
    with no taken slot farther from the wall in its column, else its first free slot."""
    free = np.flatnonzero(~h.taken)
    if not len(free):
        return -1
    d = np.hypot(h.centres[:, 0] - x, h.centres[:, 1] - y)
    for j in np.argsort(d, kind="stable").tolist():
        mine = free[h.tile_of[free] == j]
        if len(mine):
            taken = h.xy[h.taken & (h.tile_of == j)]
            for s in mine.tolist():
                sx, sy = h.xy[s]
                if not np.any((np.abs(taken[:, 0] - sx) < 0.75 * h.spacing) & (taken[:, 1] > sy)):
                    return s
            return int(mine[0])
    raise AssertionError("a free slot outside every block")


@pytest.mark.parametrize("scenario, count", [(None, 20), ("scaled.toml", 200), ("scaled.toml", 1000)])
def test_home_slot_search_gives_the_rules_slot(scenario, count):
    path = ROOT / "data/scenarios" / scenario if scenario else None
    home = Simulation(load_config(path, [f"robots.count={count}"], seed=0)).home
    rng = np.random.default_rng(count)
    side = float(home.xy.max()) + 5
    for share in (0.0, 0.3, 0.7, 0.95, 1.0):
        home.set_taken(rng.random(len(home.taken)) < share)
        for _ in range(40):
            x, y = rng.uniform(0, side, 2)
            if rng.random() < 0.3:  # halfway between two blocks' centres: a tie (when exact)
                a, b = home.centres[rng.integers(len(home.centres), size=2)]
                x, y = (a + b) / 2
            assert home.choose(x, y) == _home_choice(home, x, y)
        for _ in range(60):  # the table's free counts follow claims and releases (twice, too)
            slot = int(rng.integers(len(home.taken)))
            (home.claim if rng.random() < 0.5 else home.release)(slot)
            x, y = rng.uniform(0, side, 2)
            assert home.choose(x, y) == _home_choice(home, x, y)


MAX_STUCK_DETECTIONS = 24  # 24 x the 5 s window: nobody is without progress on a goal for 2 min


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow],
          derandomize=True, phases=[Phase.explicit, Phase.generate])
@given(n=st.integers(20, 400), energy=st.sampled_from(["emin", "2emin", "emax"]),
       strategy=st.sampled_from([0, 1]), seed=st.integers(0, 2**16))
@example(n=400, energy="emin", strategy=1, seed=0)
@example(n=386, energy="emin", strategy=0, seed=402)  # died 1.25 m from a crowded dock, before
def test_scaled_worlds_complete_without_jams(n, energy, strategy, seed):
    sim, outs = run_all([f"robots.count={n}", f"energy.level='{energy}'",
                         f"task.strategy={strategy}"], seed=seed,
                        path=ROOT / "data/scenarios/scaled.toml")
    check_invariants(sim, outs)
    assert sim.outcome == "completed", f"ended as {sim.outcome} at {sim.tick * sim.dt:.0f} s"
    assert sim.counters.dead == 0 and sim.counters.units_lost == 0
    worst = max((e.get("count") for o in outs for e in o.events if e.kind == "stuck"), default=0)
    assert worst <= MAX_STUCK_DETECTIONS, f"a robot was stuck {worst} times on one goal"


@pytest.mark.parametrize("keep", [30, 3000, 9000])
def test_nearest_cell_index_breaks_ties_by_id_and_skips_the_excluded_cell(keep):
    # queries on cell corners and edges: several free cells at the same distance, the lowest
    # id wins; the excluded cell is never the answer (the block walk opens blocks in any
    # order of equal bounds, the answer is the least (distance, id))
    from swarmlog.sim.world.cells import CellTable
    cfg = load_config(ROOT / "data/scenarios/scaled.toml", ["robots.count=1000"], seed=0)
    table = CellTable(Simulation(cfg).world)
    rng = np.random.default_rng(keep)
    for cell in rng.choice(table.n, size=table.n - keep, replace=False):
        table.visit(int(cell))
    ids = np.flatnonzero(table.free)
    for _ in range(60):
        a, b = rng.choice(ids, 2)
        x, y = (table.cx[a] + table.cx[b]) / 2, (table.cy[a] + table.cy[b]) / 2
        if rng.random() < 0.5:
            x, y = x + table.cell / 2, y - table.cell / 2  # a corner of four cells
        exclude = int(rng.choice(ids)) if rng.random() < 0.5 else -1
        rest = ids[ids != exclude]
        d2 = (table.cx[rest] - x) ** 2 + (table.cy[rest] - y) ** 2
        want = int(rest[np.flatnonzero(d2 == d2.min())].min())
        assert table.nearest(x, y, exclude) == want


def test_physics_calls_pymunk_as_its_batch_api_does():
    """Physics makes pymunk's C calls itself, with their arguments built once: the same poses,
    bit for bit, as pymunk.batch and Space.step give for the same bodies and velocities,
    through many steps of robots driven into each other and the walls."""
    import pymunk.batch as batch

    from swarmlog.sim.world.physics import _GET, _SET, Physics

    rng = np.random.default_rng(3)
    slots = rng.uniform(1.0, 3.0, (40, 2))  # crowded: contacts every step
    ours = Physics(slots, 4.0, 0.085, 0.1, substeps=2)
    ref = Physics(slots, 4.0, 0.085, 0.1, substeps=2)
    get, put = batch.Buffer(), batch.Buffer()
    put.set_float_buf(ref.velocities.ravel())
    for _ in range(300):
        pos, theta = ours.read()
        get.clear()
        batch.get_space_bodies(ref.space, _GET, get)
        want = np.frombuffer(get.float_buf(), dtype=np.float64).reshape(-1, 3)[:40]
        assert np.array_equal(pos, want[:, :2]) and np.array_equal(theta, want[:, 2])
        vel = np.column_stack([np.cos(theta), np.sin(theta), rng.uniform(-1, 1, 40)])
        ours.velocities[:40] = vel
        ref.velocities[:40] = vel
        ours.apply_velocities()
        batch.set_space_bodies(ref.space, _SET, put)
        ours.step()
        ref.space.step(0.05)
        ref.space.step(0.05)
    assert [b.velocity for b in ours.bodies] == [b.velocity for b in ref.bodies]
    assert not np.array_equal(pos, slots)  # they moved


@pytest.mark.parametrize("scenario, count, ticks", [(None, 20, 10**6), ("scaled", 200, 400)])
def test_a_run_leaves_no_cyclic_garbage(scenario, count, ticks):
    """The engine frees what it makes by reference counting (messages, hand-offs, deaths and
    all): a run's ticks leave nothing for the cyclic collector, which `drive` therefore
    pauses while it steps a run."""
    import gc

    from swarmlog.sim.config import DATA_DIR
    path = None if scenario is None else DATA_DIR / "scenarios" / f"{scenario}.toml"

    def run() -> int:
        sim = Simulation(load_config(path, [f"robots.count={count}"], seed=1))
        gc.collect()
        gc.disable()
        try:
            k = 0
            while not sim.done and k < ticks:
                sim.step()
                k += 1
            assert k >= 400 and sim.counters.messages_sent > 0
            return gc.collect()
        finally:
            gc.enable()

    run()  # the first run loads the compiled kernels (numba's loading does leave cycles)
    assert run() == 0


def test_drive_pauses_the_collector_and_still_collects_an_observers_cycles(monkeypatch):
    import gc
    import weakref

    from swarmlog.sim.core import driver

    class Cycle:
        def __init__(self):
            self.me = self

    freed = []
    seen = []

    def observer(out):
        seen.append(gc.isenabled())
        for _ in range(50):
            weakref.finalize(Cycle(), freed.append, out.tick)

    monkeypatch.setattr(driver, "GC_CHECK", 10)
    monkeypatch.setattr(driver, "GC_BACKLOG", 1_000)
    assert gc.isenabled()
    driver.drive(Simulation(load_config(None, ["run.time_limit=30"], seed=0)), [observer])
    assert seen and not any(seen)  # paused while it stepped
    assert gc.isenabled()  # and back after
    assert freed and min(freed) < 200  # the observer's cycles went during the run, not after
    gc.disable()
    try:
        driver.drive(Simulation(load_config(None, ["run.time_limit=2"], seed=0)))
        assert not gc.isenabled()  # a collector that was off stays off
    finally:
        gc.enable()
