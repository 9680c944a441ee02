"""Sweeps: resumable after SIGINT, the same bytes on Dask, and a report that equals --compare."""

import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import polars as pl
import pytest
from helpers import INTERRUPTIBLE

from swarmlog.metrics import compare, measure
from swarmlog.metrics.report import FIGURES, report
from swarmlog.recorder.reader import open_recording
from swarmlog.sweep import load_experiment, sweep

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "data/experiments/smoke.toml"


def digest(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.glob("*.mcap"))}


@pytest.fixture(scope="module")
def smoke_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("smoke")
    res = sweep(load_experiment(SMOKE), out, jobs=2)
    assert res.done == 8 and res.failed == 0
    return out


def test_thesis_grid_is_540_runs():
    exp = load_experiment(ROOT / "data/experiments/thesis.toml")
    assert len(exp.seeds) == 10 and [len(v) for v in exp.axes.values()] == [3, 3, 3, 2]
    jobs = exp.jobs()
    assert len(jobs) == 540 and len({j.key for j in jobs}) == 540


def test_sweep_writes_an_index_and_skips_done_runs(smoke_runs):
    idx = pl.read_parquet(smoke_runs / "index.parquet")
    assert idx.height == 8 and set(idx["outcome"]) == {"completed"}
    assert {"cfg:task.strategy", "cfg:robots.count", "seed", "path", "wall_s"} <= set(idx.columns)
    again = sweep(load_experiment(SMOKE), smoke_runs, jobs=2)
    assert again.skipped == 8 and again.done == 0


def _slow_experiment(tmp_path: Path) -> Path:
    p = tmp_path / "slow.toml"
    p.write_text(f"""
name = "slow"
scenario = "{ROOT / 'data/scenarios/thesis.toml'}"
seeds = [0, 1, 2]
[axes]
"robots.count" = [5, 6, 7, 8]
""")
    return p


def test_interrupted_sweep_resumes_with_every_run_once(tmp_path):
    exp = _slow_experiment(tmp_path)
    out = tmp_path / "runs"
    proc = subprocess.Popen([sys.executable, "-m", "swarmlog.cli", "sweep", str(exp), "-o", str(out),
                             "-j", "2"], start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **INTERRUPTIBLE)
    deadline = time.time() + 120
    while time.time() < deadline and len(list(out.glob("*.mcap"))) < 2:
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    done_before = len(list(out.glob("*.mcap")))
    assert proc.returncode == 130, err
    assert "resume" in err and 2 <= done_before < 12
    assert not list(out.glob("*.part"))
    for p in out.glob("*.mcap"):  # everything left behind is a finished recording
        rec = open_recording(p)
        assert rec.complete and rec.outcome == "completed"
    r = subprocess.run([sys.executable, "-m", "swarmlog.cli", "sweep", str(exp), "-o", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert f"{done_before} already done" in r.stdout
    files = sorted(out.glob("*.mcap"))
    assert len(files) == 12
    idx = pl.read_parquet(out / "index.parquet")
    assert idx.height == 12 and idx["key"].n_unique() == 12
    assert sorted(idx["path"].map_elements(lambda s: Path(s).name, return_dtype=pl.String)) == \
        [f.name for f in files]


def test_dask_gives_the_same_files(tmp_path, smoke_runs):
    from distributed import LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        res = sweep(load_experiment(SMOKE), tmp_path / "dask", dask=cl.scheduler_address)
    assert res.done == 8 and res.failed == 0
    assert digest(tmp_path / "dask") == digest(smoke_runs)


def test_report_has_every_figure_and_equals_compare(smoke_runs, tmp_path):
    path = report([smoke_runs], tmp_path / "rep", jobs=1)
    md = path.read_text()
    page = (tmp_path / "rep/report.html").read_text()
    # invariants, one section per thesis figure (4.4-4.19), the funnel, the run groups
    assert md.count("## ") == 3 + 4 * len(FIGURES)
    assert [f"Figure 4.{k}:" in md for k in range(4, 20)] == [True] * 16
    assert md.count("Missing slice:") == 4 * len(FIGURES) - 2  # smoke holds two slices
    drawn = sorted(p.name for p in (tmp_path / "rep").glob("fig_*.svg"))
    assert drawn == ["fig_4_11_time_per_task_vs_strategy.svg", "fig_4_7_distance_vs_strategy.svg"]
    assert "Thesis figure 4.7: distance per robot against strategy; held: energy emin, timeout tmin, robots 10" in md
    assert "Thesis figure" not in (tmp_path / "rep/fig_4_7_distance_vs_strategy.svg").read_text()  # captions are text
    # the page is self-contained: every figure inline as SVG, every table, no links out
    assert page.count("<svg") == len(drawn) + md.count("relay_funnel.png")
    assert page.count("<table>") == md.count("\n|---")
    import re
    refs = re.findall(r'(?:src|href)="([^"]*)"', page)
    assert all(r.startswith("#") for r in refs), refs[:5]  # only the SVGs' own glyph links
    assert "group_hash" in page and "0.1.0" in page
    assert "| 8 | 8 | 0 |" in md  # runs, completed, timeouts
    # distance vs strategy at E=emin T=tmin N=10: the numbers of `metrics --compare strategy`
    m = measure([smoke_runs])
    keep = m.robots.filter(pl.col("cfg:robots.count") == "10")
    sub = type(m)(keep, m.runs.filter(pl.col("cfg:robots.count") == "10"), [], m.config_keys)
    summary, tests = compare(sub, ["task.strategy"])
    dist = summary.filter(pl.col("metric") == "distance")
    for row in dist.iter_rows(named=True):
        name = "distance travelled (m)"
        assert f"| {name} | {row['group']} | {row['n']} | {row['median']:.4g} | {row['iqr']:.4g} |" in md
        assert f"<td>{name}</td><td>{row['group']}</td><td>{row['n']}</td><td>{row['median']:.4g}</td>" in page
    t = tests.filter(pl.col("metric") == "distance").row(0, named=True)
    assert f"p = {t['p_value']:.3g}" in md and f"shift {t['shift']:+.3g}" in md
    # the relay funnel against the two parameters the smoke grid varies, from the same runs
    assert (tmp_path / "rep/funnel_vs_strategy/relay_funnel.png").stat().st_size > 1000
    assert "funnel_vs_robots/relay_funnel.png" in md and "funnel_vs_timeout" not in md
    from swarmlog.metrics.funnel_plot import funnel_table
    runs = m.runs.with_columns(pl.col("cfg:task.strategy").alias("group"))
    table = funnel_table(runs, ["0", "1"])
    assert table["requests"].sum() == m.runs["requests_sent"].sum() > 0
    assert all(0 <= v <= 1 for v in table["handed off"].to_list())


def test_a_report_in_two_processes_writes_the_same_files(smoke_runs, tmp_path):
    # jobs=2: the figures are laid out and written by the measuring processes, from pickles
    one, two = report([smoke_runs], tmp_path / "one", jobs=1), report([smoke_runs], tmp_path / "two", jobs=2)
    files = sorted(p.relative_to(one.parent) for p in one.parent.rglob("*") if p.is_file())
    assert sorted(p.relative_to(two.parent) for p in two.parent.rglob("*") if p.is_file()) == files
    assert len([f for f in files if f.suffix == ".svg"]) >= 4
    for f in files:
        assert (one.parent / f).read_bytes() == (two.parent / f).read_bytes(), f


def test_a_figure_that_cannot_be_written_in_a_worker_fails_its_rendering(tmp_path):
    from swarmlog.metrics.api import pool
    from swarmlog.metrics.figures import plt_agg, rendering, save_figure
    (tmp_path / "fig.svg").mkdir()  # where the SVG should go
    fig, ax = plt_agg().subplots()
    ax.plot([0, 1], [1, 0])
    with pool(jobs=2, tasks=2) as ex, pytest.raises(IsADirectoryError), rendering(ex):
        paths = save_figure(fig, tmp_path / "fig")
        assert paths == [tmp_path / "fig.svg", tmp_path / "fig.png"]  # named at once, written later


def test_a_report_of_a_recording_cut_before_its_first_tick(smoke_runs, tmp_path):
    from mcap.reader import make_reader
    good = sorted(smoke_runs.glob("*.mcap"))[0]
    with open(good, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    (tmp_path / "runs").mkdir()
    cut = tmp_path / "runs" / "cut.mcap"  # its config and world, no tick: a run killed at once
    cut.write_bytes(good.read_bytes()[:chunks[1].chunk_start_offset])
    assert open_recording(cut).ticks == 0
    md = report([tmp_path / "runs"], tmp_path / "rep", jobs=1).read_text()
    assert "| 1 | 0 | 0 | 1 | 1 | 0 | 0 | 0 | 0 | 0 | - |" in md  # no minimum battery to give


def test_a_measuring_worker_that_dies_is_one_error_not_a_broken_pool(smoke_runs):
    from swarmlog import SwarmlogError
    from swarmlog.metrics.api import pool
    with pool(jobs=2, tasks=2) as ex:
        ex.submit(os._exit, 1)  # one worker ends as a killed one would: the pool is broken
        with pytest.raises(SwarmlogError, match="worker process died"):
            measure([smoke_runs], jobs=2, executor=ex)


def test_bad_experiment_file_is_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[axes]\n"robots.cont" = [1, 2]\n')
    r = subprocess.run([sys.executable, "-m", "swarmlog.cli", "sweep", str(bad), "-o", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1 and "robots" in r.stderr


FUTURE = {"future_buffers": 60, "future_energy_robots": 80, "future_exchange": 20, "future_recovery": 20}


def test_future_work_experiments_are_bundled_with_ten_seeds_each():
    from dataclasses import replace
    for name, runs in FUTURE.items():
        exp = load_experiment(name)  # by its bundled name
        assert exp.seeds == list(range(10)) and len(exp.jobs()) == runs
        assert len(replace(exp, seeds=[0]).jobs()) == runs // 10
    faults = load_experiment("future_recovery").fixed["faults"]
    assert [f["robot"] for f in faults] == [3, 7, 11]  # losses need deaths: drained batteries


@pytest.fixture(scope="module")
def future_runs(tmp_path_factory):
    from dataclasses import replace
    out = tmp_path_factory.mktemp("future")
    for name in ("future_exchange", "future_recovery"):
        res = sweep(replace(load_experiment(name), seeds=[0, 1, 2]), out / name, jobs=2)
        assert res.done == 6 and res.failed == 0
    return out


def test_report_compares_each_future_work_experiment_it_finds(future_runs, smoke_runs, tmp_path):
    from swarmlog.metrics.report_future import EXTENSIONS, experiment_runs
    # the smoke grid varies no extension: no future-work section
    assert "Future work" not in report([smoke_runs], tmp_path / "plain", jobs=1).read_text()
    path = report([future_runs / "future_exchange", future_runs / "future_recovery", smoke_runs],
                  tmp_path / "rep", jobs=1)
    md, page = path.read_text(), (tmp_path / "rep/report.html").read_text()
    assert "## Future work: Dynamic exchange points" in md and "## Future work: Data-loss handling" in md
    assert "Bigger buffers" not in md and "Energy robots" not in md
    for stem in ("future_dynamic_exchange_points", "future_data_loss_handling"):
        assert (tmp_path / f"rep/{stem}.svg").stat().st_size > 1000
        assert f"{stem}.png" in md
    # each comparison holds its own experiment's runs only, every (config, seed) once
    m = measure([future_runs / "future_exchange", future_runs / "future_recovery", smoke_runs])
    exp = experiment_runs(m, next(e for e in EXTENSIONS if e.name == "Data-loss handling"))
    assert exp.runs.height == 6 and set(exp.runs["cfg:recovery.enabled"]) == {"False", "True"}
    assert set(exp.runs["cfg:robots.count"]) == {"20"}  # not the smoke grid's
    summary, tests = compare(exp, ["recovery.enabled"], metrics=("units_recovered",), scopes=("run",))
    for row in summary.iter_rows(named=True):
        assert (f"| units recovered | run | {row['group']} | {row['n']} | {row['median']:.4g} |"
                in md)
        assert f"<td>units recovered</td><td>run</td><td>{row['group']}</td>" in page
    t = tests.row(0, named=True)
    assert f"units recovered: {t['test']} over 6 runs, p = {t['p_value']:.3g}" in md
    lost = exp.runs.filter(pl.col("cfg:recovery.enabled") == "True")
    assert lost["units_recovered"].to_list() == lost["units_lost"].to_list()
    assert page.count("<svg") == md.count(".png)")
