"""Metrics from the file alone equal what the simulator counted; compare and CLI behave."""

import ast
import subprocess
import sys
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from swarmlog.metrics import compare, compute, measure
from swarmlog.metrics.compare import resolve_keys
from swarmlog.metrics.compute import TASKS
from swarmlog.recorder.reader import open_recording
from swarmlog.session import record
from swarmlog.sim import load_config
from swarmlog.sim.controllers.thesis.vocabulary import STATE_NAMES
from swarmlog.sim.controllers.thesis.vocabulary import VOCABULARY as THESIS_VOCABULARY

ROOT = Path(__file__).resolve().parents[1]

CASES = [
    (["robots.count=10", "energy.level='emin'", "task.strategy=0"], 1),
    (["robots.count=10", "energy.level='2emin'", "task.strategy=1"], 2),
    (["robots.count=20", "energy.level='emax'", "task.strategy=0"], 3),
    (["robots.count=20", "energy.level='emin'", "task.strategy=1", "task.timeout='tmax'"], 4),
    (["robots.count=10", "faults=[{robot=2, kind='drain', factor=30.0}]"], 5),
]


@pytest.mark.parametrize("overrides, seed", CASES)
def test_metrics_equal_the_simulators_own_counters(tmp_path, overrides, seed):
    cfg = load_config(None, overrides, seed=seed)
    res = record(cfg, tmp_path / "r.mcap")
    m = compute(open_recording(tmp_path / "r.mcap"))
    c = res.counters
    r = m.per_robot
    assert r["deposits_gatherer"].to_list() == c.deposits_by_robot[:, 0].tolist()
    assert r["deposits_relayer"].to_list() == c.deposits_by_robot[:, 1].tolist()
    assert r["recharges"].to_list() == c.recharges.tolist()
    assert m.per_run["dead_robots"] == c.dead and m.per_run["units_lost"] == c.units_lost
    assert m.per_run["units_sensed"] == c.units_sensed
    assert m.per_run["stuck_events"] == c.stuck
    # the simulator's own state counts, grouped by the tasks its controller declares
    tasks = [s.task for s in THESIS_VOCABULARY.states]
    for task in TASKS:
        ticks = sum((c.state_ticks[:, k] for k, t in enumerate(tasks) if t == task),
                    np.zeros(len(c.distance), np.int64))
        assert np.array_equal(np.rint(r[f"time_{task}_s"].to_numpy() / cfg.run.dt), ticks), task
    np.testing.assert_allclose(r["distance"].to_numpy(), c.distance, rtol=1e-9, atol=0)
    assert m.per_run["outcome"] == res.outcome


def _tiny(tmp_path) -> Path:
    """A scenario whose every number can be stated: one robot, 2x2 cells, one blob."""
    p = tmp_path / "tiny.toml"
    p.write_text("""
name = "tiny"
[arena]
side = 2.0
[world]
sinks = [[0.5, 0.3]]
docks = [[1.5, 0.3]]
exchange_points = [[1.0, 1.0]]
blobs = 1
[robots]
count = 1
slot_keepout = 0.0
slots_per_row = 1
slot_first_row_y = 0.3
[task]
sense_time = 2.0
""")
    return p


def test_hand_made_recording_with_known_answers(tmp_path):
    cfg = load_config(_tiny(tmp_path), [], seed=0)
    record(cfg, tmp_path / "t.mcap")
    rec = open_recording(tmp_path / "t.mcap")
    m = compute(rec)
    run = m.per_run
    assert run["outcome"] == "completed" and run["units_sensed"] == 1
    assert run["deposits_gatherer"] == 1 and run["deposits_relayer"] == 0  # nobody to relay to
    assert run["dead_robots"] == 0 and run["units_lost"] == 0 and run["recharges"] == 0
    assert run["coverage"] == 1.0 and m.coverage["cells_visited"].to_list()[-1] == 4
    a = rec.robot_arrays()
    # sensing a blob is 2.0 s of `sense` = 20 ticks; the three empty cells take 0 ticks
    assert m.per_robot["time_gatherer_s"][0] == pytest.approx(
        (a["state"][:, 0] == STATE_NAMES.index("explore")).sum() * 0.1 + 2.0)
    assert (a["state"][:, 0] == STATE_NAMES.index("sense")).sum() == 20
    # the path is the sum of per-tick steps, and never shorter than the straight lines it took
    assert m.per_robot["distance"][0] > 2.0
    assert m.per_robot["time_relayer_s"][0] == 0.0 and m.per_robot["time_idle_s"][0] == 0.0
    total = sum(m.per_robot[f"time_{t}_s"][0] for t in TASKS)
    assert total == pytest.approx(rec.ticks * 0.1)


@pytest.fixture(scope="module")
def two_groups(tmp_path_factory):
    d = tmp_path_factory.mktemp("grp")
    for strategy in (0, 1):
        for seed in (0, 1):
            cfg = load_config(None, ["robots.count=10", f"task.strategy={strategy}"], seed=seed)
            record(cfg, d / f"s{strategy}-{seed}.mcap")
    return d


def test_compare_two_groups(two_groups, tmp_path):
    m = measure([two_groups], jobs=2)
    assert m.runs.height == 4 and m.robots.height == 40 and not m.errors
    keys = resolve_keys("strategy", m)
    summary, tests = compare(m, keys)
    dist = summary.filter((pl.col("metric") == "distance") & (pl.col("scope") == "robot"))
    names = ["strategy 0 (max energy)", "strategy 1 (nearest)"]
    assert dist["group"].to_list() == names and dist["n"].to_list() == [20, 20]
    for g in (0, 1):
        v = m.robots.filter(pl.col("cfg:task.strategy") == str(g))["distance"].to_numpy()
        row = dist.filter(pl.col("group") == names[g])
        assert row["median"][0] == pytest.approx(np.median(v))
        assert row["iqr"][0] == pytest.approx(np.percentile(v, 75) - np.percentile(v, 25))
    t = tests.filter((pl.col("metric") == "distance") & (pl.col("scope") == "robot"))
    assert t["test"][0] == "mann-whitney-u" and 0 <= t["p_value"][0] <= 1


def test_cli_compare_writes_the_table(two_groups, tmp_path):
    out = tmp_path / "cmp.csv"
    r = subprocess.run([sys.executable, "-m", "swarmlog.cli", "metrics", str(two_groups),
                        "--compare", "strategy", "-o", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "mann-whitney-u" in r.stdout and f"-> {out}" in r.stdout
    df = pl.read_csv(out)
    assert {"metric", "group", "median", "p_value", "shift", "verdict"} <= set(df.columns)
    assert set(df["group"].unique()) == {"strategy 0 (max energy)", "strategy 1 (nearest)"}


def test_cli_unknown_compare_key_lists_the_keys(two_groups):
    r = subprocess.run([sys.executable, "-m", "swarmlog.cli", "metrics", str(two_groups),
                        "--compare", "colour"], capture_output=True, text=True)
    assert r.returncode == 1 and "keys available" in r.stderr and "robots.count" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("ext", ["csv", "parquet", "json"])
def test_out_formats(two_groups, tmp_path, ext):
    out = tmp_path / f"m.{ext}"
    r = subprocess.run([sys.executable, "-m", "swarmlog.cli", "metrics", str(two_groups),
                        "--per", "robot", "-o", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    df = {"csv": pl.read_csv, "parquet": pl.read_parquet, "json": pl.read_json}[ext](out)
    assert df.height == 40 and "distance" in df.columns


def test_bad_files_in_a_folder_are_listed_and_the_rest_measured(two_groups, tmp_path):
    d = tmp_path / "mixed"
    d.mkdir()
    for p in two_groups.glob("*.mcap"):
        (d / p.name).write_bytes(p.read_bytes())
    (d / "junk.mcap").write_text("nope")
    cut = next(two_groups.glob("*.mcap")).read_bytes()
    (d / "cut.mcap").write_bytes(cut[: len(cut) * 2 // 3])
    r = subprocess.run([sys.executable, "-m", "swarmlog.cli", "metrics", str(d), "-o",
                        str(tmp_path / "o.json")], capture_output=True, text=True)
    assert r.returncode == 1
    assert "junk.mcap: not an MCAP file" in r.stderr and "Traceback" not in r.stderr
    assert "cut.mcap is incomplete" in r.stderr
    runs = pl.read_json(tmp_path / "o.json")
    assert runs.height == 5 and runs.filter(~pl.col("complete")).height == 1


def test_metrics_and_replay_never_import_sim():
    for pkg in ("metrics", "replay"):
        for f in (ROOT / pkg).glob("*.py"):
            tree = ast.parse(f.read_text())
            for node in ast.walk(tree):
                names = []
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.module:
                    names = [node.module]
                for n in names:
                    assert not (n == "swarmlog.sim" or n.startswith("swarmlog.sim.")), f"{f} imports {n}"
    code = ("import sys; import swarmlog.metrics, swarmlog.replay; "
            "print(any(m.startswith('swarmlog.sim') for m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.strip() == "False"


def _constructed(shift: float, seed: int = 0, runs: int = 6, robots: int = 40):
    """Two strategy groups; robots of one run share that run's offset (its world, its seed),
    the groups differ by `shift`."""
    from swarmlog.metrics.api import Measured
    rng = np.random.default_rng(seed)
    rows = []
    for g in (0, 1):
        for r in range(runs):
            offset = rng.normal(0.0, 1.0)
            for v in offset + g * shift + rng.normal(0.0, 0.05, robots):
                rows.append({"path": f"g{g}r{r}", "cfg:task.strategy": str(g), "distance": v})
    robots_df = pl.DataFrame(rows)
    runs_df = robots_df.group_by("path", "cfg:task.strategy", maintain_order=True).agg(
        pl.col("distance").median().alias("units_deposited"))
    return Measured(robots_df, runs_df, [], ["task.strategy"])


def test_robots_of_one_run_are_not_independent_samples():
    from swarmlog.metrics.stats import rank_test
    m = _constructed(shift=0.4)
    pooled = [m.robots.filter(pl.col("cfg:task.strategy") == g)["distance"].to_numpy() for g in "01"]
    assert rank_test(pooled)[1] < 0.05  # 240 "samples" a side: a spurious finding
    _, tests = compare(m, ["task.strategy"], metrics=("distance",), scopes=("robot",))
    t = tests.row(0, named=True)
    assert t["unit"].startswith("run") and t["runs"] == 12
    assert t["p_value"] > 0.05 and t["verdict"] == "no difference found"
    assert t["ci_low"] <= 0 <= t["ci_high"]


def test_a_direction_the_holm_corrected_test_does_not_carry_is_said_so():
    # 8 runs a side, the last group 3.5 higher: alone, Mann-Whitney p 0.021 and the interval
    # [0.5, 6.5] excludes zero ("higher"); compared with two more such metrics, Holm makes
    # every p 0.062, and the verdict must not claim a difference the corrected test rejects
    from swarmlog.metrics.api import Measured
    a = np.arange(8.0)
    runs = pl.DataFrame({"path": [f"r{i}" for i in range(16)],
                         "cfg:task.strategy": ["0"] * 8 + ["1"] * 8,
                         **{k: np.concatenate([a, a + 3.5])
                            for k in ("units_deposited", "recharges", "messages_sent")}})
    robots = pl.DataFrame({"path": runs["path"], "cfg:task.strategy": runs["cfg:task.strategy"]})
    m = Measured(robots, runs, [], ["task.strategy"])
    _, one = compare(m, ["task.strategy"], metrics=("units_deposited",), scopes=("run",))
    t = one.row(0, named=True)
    assert t["p_holm"] < 0.05 and t["ci_low"] > 0 and t["verdict"] == "higher"
    _, three = compare(m, ["task.strategy"], scopes=("run",),
                       metrics=("units_deposited", "recharges", "messages_sent"))
    assert three.height == 3
    for t in three.iter_rows(named=True):
        assert t["ci_low"] > 0 and t["p_holm"] >= 0.05 and not t["significant"]
        assert t["verdict"] == "higher, not significant after Holm", t
    # a report section correcting over a family of its own (one test here) re-reads the verdict
    from swarmlog.metrics.compare import holm_corrected
    (alone,) = holm_corrected([three.row(0, named=True)])
    assert alone["p_holm"] == alone["p_value"] < 0.05 and alone["significant"]
    assert alone["verdict"] == "higher"


def test_a_real_shift_is_found_at_the_run_level_too():
    from swarmlog.metrics.stats import rank_test
    m = _constructed(shift=4.0)
    pooled = [m.robots.filter(pl.col("cfg:task.strategy") == g)["distance"].to_numpy() for g in "01"]
    assert rank_test(pooled)[1] < 0.05
    _, tests = compare(m, ["task.strategy"], metrics=("distance", "units_deposited"))
    by = {(r["scope"], r["metric"]): r for r in tests.iter_rows(named=True)}
    for key in (("robot", "distance"), ("run", "units_deposited")):
        t = by[key]
        assert t["p_holm"] < 0.05 and t["significant"] and t["verdict"] == "higher", key
        assert 2.0 < t["ci_low"] <= t["shift"] <= t["ci_high"] < 6.0, key  # about the true 4
    # Holm over the two metrics: each p is at least its raw value and at most twice it
    for t in by.values():
        assert t["p_value"] <= t["p_holm"] <= min(1.0, 2 * t["p_value"])


def test_compare_plots_are_the_reports_figures(two_groups, tmp_path):
    r = subprocess.run([sys.executable, "-m", "swarmlog.cli", "metrics", str(two_groups),
                        "--compare", "strategy", "--plot", str(tmp_path / "p")],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    for name in ("distance", "time_per_task", "throughput", "recharges", "relay_funnel"):
        svg = (tmp_path / "p" / f"{name}.svg").read_text()
        assert "<svg" in svg and "0 (max energy)" in svg and "1 (nearest)" in svg, name
    assert "simulated time (s)" in (tmp_path / "p" / "throughput.svg").read_text()
    assert (tmp_path / "p" / "every_metric" / "robot_distance.png").stat().st_size > 1000
