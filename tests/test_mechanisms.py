"""The reproduction study's mechanism tables (metrics/mechanisms.py) against the simulator's own
counters and the recording's messages: every unit, request, application and robot once."""

import json

import polars as pl
import pytest

from swarmlog.metrics.mechanisms import one, study
from swarmlog.metrics.mechanisms_plot import draw_all
from swarmlog.recorder.reader import open_recording
from swarmlog.session import record
from swarmlog.sim import load_config


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    path = tmp_path_factory.mktemp("mech") / "r.mcap"
    cfg = load_config(None, ["robots.count=14", "energy.level='emin'", "task.strategy=0"], seed=3)
    res = record(cfg, path)
    return path, res.counters


def test_tables_account_for_every_unit_request_application_and_robot(run):
    path, c = run
    got, tables = one(path)
    assert got == str(path) and tables is not None
    rec = open_recording(path)
    msgs, ev = rec.messages(), rec.events()
    sent = msgs.filter(pl.col("status") == "sent")
    unit = tables["unit"]
    assert unit.filter(pl.col("role") == "gatherer").height == int(c.deposits_by_robot[:, 0].sum())
    assert unit.filter(pl.col("role") == "relayer").height == int(c.deposits_by_robot[:, 1].sum())
    assert (unit["far"] == (unit["sink_distance"] >= 7.5)).all()
    requests = sent.filter(pl.col("type") == "relay_request")
    assert tables["request"].height == requests.height
    assert int(tables["request"]["served"].sum()) == ev.filter(pl.col("kind") == "data_transferred").height
    assert tables["application"].height == sent.filter(pl.col("type") == "available_response").height
    budget = tables["budget"].sort("robot")
    assert budget["recharges"].to_list() == c.recharges.tolist()
    assert budget.height == 14 and (budget["capacity"] > 0).all()
    # every table carries the run's setting, the thesis's default answer rule included
    assert set(tables["request"]["answer"]) == {"one"}
    assert json.loads(requests["payload"][0])["closes"] > requests["tick"][0]


def test_applicants_per_request_are_the_robots_that_applied_to_it(run):
    path, _ = run
    _, tables = one(path)
    msgs = open_recording(path).messages()
    apps = (msgs.filter((pl.col("type") == "available_response") & (pl.col("status") == "sent"))
            .with_columns(request=pl.col("payload").str.json_path_match("$.request").cast(pl.Int64)))
    per = apps.group_by("request").agg(pl.col("sender").n_unique().alias("n"))
    req = (msgs.filter((pl.col("type") == "relay_request") & (pl.col("status") == "sent"))
           .with_columns(request=pl.col("payload").str.json_path_match("$.request").cast(pl.Int64)))
    want = req.join(per, on="request", how="left")["n"].fill_null(0).to_list()
    assert tables["request"]["applicants"].to_list() == want and sum(want) > 0


def test_study_and_figures_from_a_folder(run, tmp_path):
    path, _ = run
    tables = study([path.parent], jobs=1)
    assert tables["budget"].height == 14
    figs = draw_all({"one run": tables}, tmp_path)
    assert figs and all(p.exists() and p.stat().st_size > 1000 for p in figs)
