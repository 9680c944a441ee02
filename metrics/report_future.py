"""The report's "Future work" section: one comparison per extension of thesis section 5.3 that
the runs vary (data/experiments/future_*.toml), each with its metrics side by side as boxes,
a table of medians and IQRs, and the tests over runs (metrics/stats.py through compare())."""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl

from swarmlog.metrics.api import Measured
from swarmlog.metrics.compare import (
    compare,
    describe_test,
    group_values,
    holm_corrected,
    levels,
    with_groups,
)
from swarmlog.metrics.figures import boxes, plt_agg, save_figure
from swarmlog.metrics.labels import key_name, metric_name, value_name
from swarmlog.metrics.report_doc import Block
from swarmlog.palette import TASK_COLOURS


@dataclass(frozen=True)
class Extension:
    name: str
    keys: tuple[str, ...]  # what the experiment switches (compared together)
    split: tuple[str, ...]  # compared separately at each level of these, if they vary
    metrics: tuple[tuple[str, str, str], ...]  # (scope, column, label with unit)
    about: str


COMMON = (("run", "completion_time_s", "completion time (s)"),
          ("robot", "distance", "distance per robot (m)"),
          ("robot", "recharges", "recharges per robot"))
EXTENSIONS = (
    Extension("Bigger buffers", ("robots.buffer_capacity", "task.multi_collect"), (), COMMON + (
        ("run", "units_per_handoff", "units per hand-off"),
        ("run", "units_per_deposit_relayer", "units per relayer deposit"),
        ("run", "units_per_deposit_gatherer", "units per gatherer deposit"),
        ("run", "relayer_share", "relayer share of deposits")),
        "A gatherer asks for a relay when its buffer is full and accepts only a relayer that "
        "can carry all of it; with multi_collect a relayer with room left serves another "
        "gatherer before it deposits."),
    Extension("Energy robots (Task C)", ("chargers.count", "chargers.mode"), ("energy.level",),
              COMMON + (
        ("robot", "time_recharge_s", "time recharging or waiting for energy (s/robot)"),
        ("run", "energy_delivered", "energy delivered by energy robots (units/run)"),
        ("run", "dock_visits_others", "dock visits of the other robots (per run)"),
        ("run", "dock_visits_energy_robots", "dock visits of the energy robots (per run)")),
        "Energy robots patrol a section each and top up robots that run low, which then need "
        "not drive to the dock; chargers.count 0 is the thesis."),
    Extension("Dynamic exchange points", ("task.exchange",), (), COMMON + (
        ("run", "handoffs_per_request", "hand-offs per relay request"),
        ("run", "relayer_share", "relayer share of deposits"),
        ("robot", "time_exchange_s", "time recruiting or exchanging (s/robot)")),
        "The gatherer picks a free cell halfway to its sink for the hand-off and tells the "
        "relayer in the accept, instead of the three fixed exchange grids."),
    Extension("Data-loss handling", ("recovery.enabled",), (), (
        ("run", "units_deposited", "units deposited"),
        ("run", "units_lost", "units lost with a robot"),
        ("run", "units_recovered", "units recovered"),
        ("run", "recovery_time_s", "loss to re-deposit (s, median per run)"),
        *COMMON),
        "Three robots' batteries drain 40x (faults). With recovery a dead robot's holdings lapse "
        "from the shared table after the lease and their cells are visited again."),
)


@functools.cache
def _thesis() -> dict:
    """The thesis default scenario, read from the shipped data (metrics never import sim)."""
    import tomllib
    from importlib.resources import files
    return tomllib.loads(files("swarmlog.data").joinpath("scenarios/thesis.toml").read_text("utf-8"))


def _default(key: str) -> str:
    """The thesis default of a config key, as the runs table spells values."""
    v = _thesis()
    for part in key.split("."):
        v = v[part]
    return str(v)


_SEED = ("cfg:run.seed", "cfg:seed")


def _moot(df: pl.DataFrame, cols: list[str]) -> pl.DataFrame:
    """With the extension's switch (its first key) off, its other keys change nothing (two
    energy robot modes of no energy robot are one setting): they read as their defaults."""
    switch, off = cols[0], _default(cols[0][4:])
    return df.with_columns([pl.when(pl.col(switch) == off).then(pl.lit(_default(c[4:])))
                            .otherwise(pl.col(c)).alias(c) for c in cols[1:]])


def experiment_runs(m: Measured, ext: Extension) -> Measured | None:
    """The runs of this extension's experiment, wherever they sit among others: the runs with
    the extension on fix every other setting (but its split keys); every run with those
    settings is in, on or off, each setting and seed once (a thesis-default run recorded by two
    experiments, or with a moot key set two ways, is one run). None when no run has the
    extension on."""
    ext_cols = [f"cfg:{k}" for k in ext.keys if f"cfg:{k}" in m.runs.columns]
    if not ext_cols or ext_cols[0] != f"cfg:{ext.keys[0]}":
        return None
    runs = _moot(m.runs, ext_cols)
    on = runs.filter(pl.col(ext_cols[0]) != _default(ext.keys[0]))
    if not on.height:
        return None
    split = [f"cfg:{k}" for k in ext.split if f"cfg:{k}" in runs.columns]
    free = set(ext_cols) | set(split) | set(_SEED)
    held = {c: on[c][0] for c in runs.columns
            if c.startswith("cfg:") and c not in free and on[c].n_unique() == 1}
    for c, v in held.items():
        runs = runs.filter(pl.col(c) == v)
    runs = runs.unique(subset=[*ext_cols, *split, "seed"], keep="first", maintain_order=True)
    robots = _moot(m.robots.filter(pl.col("path").is_in(runs["path"].implode())), ext_cols)
    return Measured(robots, runs, [], m.config_keys, None)


def _figure(sub: Measured, ext: Extension, keys: list[str], path: Path) -> list[Path]:
    """The extension's metrics side by side, one panel each, one box per group."""
    plt = plt_agg()
    frames = {"robot": with_groups(sub.robots, keys)[0], "run": with_groups(sub.runs, keys)[0]}
    groups = with_groups(sub.runs, keys)[1]
    off = _default(ext.keys[0])
    ticks = ["off (thesis)" if t[0] == off else "\n".join(value_name(k, v) for k, v in zip(keys, t, strict=True))
             for t in group_values(sub.runs, keys)]
    k = len(ext.metrics)
    cols = min(k, 4)
    rows = -(-k // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.1 * cols, 2.9 * rows + 0.6), squeeze=False)
    colour = TASK_COLOURS["energy"] if "chargers.count" in keys else (120, 120, 120)
    for ax, (scope, col, label) in zip(axes.ravel(), ext.metrics, strict=False):
        df = frames[scope]
        data = []
        for g in groups:
            v = (df.filter(pl.col("group") == g)[col].drop_nulls().cast(pl.Float64).to_numpy()
                 if col in df.columns else np.zeros(0))
            data.append(v[np.isfinite(v)])
        boxes(ax, data, range(len(groups)), colour)
        ax.set_xticks(range(len(groups)), ticks, fontsize=7)
        ax.set_title(label, fontsize=8.5)
    for ax in axes.ravel()[k:]:
        ax.axis("off")
    return save_figure(fig, path)


def _tests(tests: list[dict]) -> list[str]:
    return [describe_test(t) + f" ({t['scope']})" for t in tests]


def _table(summary: pl.DataFrame, ext: Extension) -> pl.DataFrame:
    order = {col: i for i, (_, col, _) in enumerate(ext.metrics)}
    return (summary.with_columns(pl.col("metric").replace_strict(order, default=99).alias("_o"))
            .sort("_o", maintain_order=True).drop("_o")
            .select("metric", "scope", "group", "n", "median", "q1", "q3", "mean")
            .with_columns(pl.col("metric").map_elements(metric_name, return_dtype=pl.String)))


def future_sections(m: Measured, out: Path) -> list[Block]:
    """One comparison per extension whose keys the runs vary; nothing when none does."""
    doc: list[Block] = []
    for ext in EXTENSIONS:
        exp = experiment_runs(m, ext)
        if exp is None:
            continue
        keys = [k for k in ext.keys if len(levels(exp, k)) >= 2]
        if not keys:
            continue
        splits = [k for k in ext.split if len(levels(exp, k)) >= 2]
        held_at = [{}] if not splits else [{splits[0]: v} for v in levels(exp, splits[0])]
        doc += [Block("h2", f"Future work: {ext.name}"), Block("p", ext.about)]
        for held in held_at:
            sub = exp.where(held)
            wanted = tuple(c for _, c, _ in ext.metrics)
            summary, tests = compare(sub, keys, metrics=wanted)
            scope_of = {c: s for s, c, _ in ext.metrics}
            keep = [scope_of.get(mt) == sc for mt, sc in zip(summary["metric"], summary["scope"], strict=True)]
            summary = summary.filter(pl.Series(keep))
            keep_t = [scope_of.get(mt) == sc for mt, sc in zip(tests["metric"], tests["scope"], strict=True)]
            tests = tests.filter(pl.Series(keep_t))
            # Holm over this comparison's own tests (compare() corrected over both scopes)
            tests = holm_corrected(tests.to_dicts())
            where = ", ".join(f"{k} = {v}" for k, v in held.items()) or "the thesis default otherwise"
            slug = ext.name.split(" (")[0].lower().replace(" ", "_").replace("-", "_")
            stem = out / (f"future_{slug}" + "".join(f"_{v}" for v in held.values()))
            caption = (f"{ext.name}: one box per group of runs, by {' and '.join(key_name(k) for k in keys)} "
                       f"(tick labels top to bottom; off: the thesis, {key_name(keys[0])} {_default(keys[0])}); "
                       f"{where}. {sub.runs.height} runs; robot metrics pool robots x seeds, run "
                       "metrics one value per run; whiskers 1.5 IQR, outliers not drawn.")
            files = _figure(sub, ext, keys, stem)
            doc += [Block("fig", caption, files), Block("table", df=_table(summary, ext)),
                    Block("list", items=_tests(tests))]
    return doc
