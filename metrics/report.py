"""The thesis's figure set (figures 4.4-4.19, the slices of its parameter tables 4.2-4.17)
from a folder of recordings, through metrics only."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import polars as pl

from swarmlog import SwarmlogError, cannot_write
from swarmlog.levels import GRID_PARAMS
from swarmlog.metrics import figures
from swarmlog.metrics.api import Measured, died_as_error, expand_paths, measure, pool
from swarmlog.metrics.compare import compare, describe_test, level_key, levels, with_groups
from swarmlog.metrics.labels import metric_name
from swarmlog.metrics.report_controllers import controller_sections
from swarmlog.metrics.report_doc import Block, render_html, render_md
from swarmlog.metrics.report_findings import findings_sections
from swarmlog.metrics.report_future import future_sections

NAMES = {"T": "timeout", "E": "energy", "N": "robots", "S": "strategy"}

FIGURES = {  # metric group -> (columns, thesis figures, {varied: held})
    "distance": (("distance",), "4.4-4.7", {
        "T": {"E": "emin", "N": "20", "S": "1"}, "E": {"T": "tmin", "N": "14", "S": "0"},
        "N": {"E": "2emin", "T": "2tmin", "S": "0"}, "S": {"E": "emin", "T": "tmin", "N": "10"}}),
    "time_per_task": (("frac_gatherer", "frac_relayer", "frac_exchange", "frac_idle",
                       "frac_recharge", "frac_deposition", "frac_near", "frac_far"), "4.8-4.11", {
        "T": {"E": "emin", "N": "10", "S": "0"}, "E": {"T": "2tmin", "N": "20", "S": "0"},
        "N": {"E": "emax", "T": "tmax", "S": "1"}, "S": {"E": "emin", "T": "tmin", "N": "14"}}),
    "throughput": (("deposits_gatherer", "deposits_relayer"), "4.12-4.15", {
        "T": {"E": "emin", "N": "14", "S": "1"}, "E": {"T": "2tmin", "N": "14", "S": "0"},
        "N": {"E": "emax", "T": "tmax", "S": "1"}, "S": {"E": "2emin", "T": "2tmin", "N": "10"}}),
    "recharges": (("recharges",), "4.16-4.19", {
        "T": {"E": "2emin", "N": "14", "S": "0"}, "E": {"T": "2tmin", "N": "14", "S": "0"},
        "N": {"E": "emax", "T": "tmax", "S": "1"}, "S": {"E": "2emin", "T": "tmax", "N": "20"}}),
}


@dataclass
class Slice:
    group: str
    varied: str
    held: dict
    columns: tuple[str, ...]
    figures: str
    summary: pl.DataFrame | None  # compare() rows for these columns
    tests: pl.DataFrame | None
    missing: str  # why the slice could not be drawn ("" when drawn)
    files: list[Path]
    number: str = ""  # its thesis figure
    caption: str = ""

    @property
    def title(self) -> str:
        return f"{TITLES[self.group]} against {NAMES[self.varied]}"


TITLES = {"distance": "distance per robot", "time_per_task": "time per task",
          "throughput": "data throughput by role", "recharges": "recharges per robot"}
_ORDER = "TENS"  # the figures of a group, in the order of the thesis's parameter table


def _number(figs: str, varied: str) -> str:
    first = figs.split("-")[0]
    major, minor = first.split(".")
    return f"{major}.{int(minor) + _ORDER.index(varied)}"


def _draw(group: str, sub: Measured, key: str, levels: list[str], stem: Path):
    if group == "distance":
        return figures.distance(sub.robots, key, levels, stem)
    if group == "time_per_task":
        return figures.time_per_task(sub.robots, key, levels, stem)
    if group == "throughput":
        return figures.throughput(sub.robots, sub.runs, sub.throughput, key, levels, stem)
    return figures.recharges(sub.robots, key, levels, stem)


def caption(group: str, number: str, varied: str, held: dict, robots: int, runs: int) -> str:
    """The caption of one thesis figure: what it shows, the parameters held, and how its data
    is pooled (the tests are over runs, in the text under it)."""
    held_text = ", ".join(f"{NAMES[k]} {v}" for k, v in held.items())
    head = f"Thesis figure {number}: {TITLES[group]} against {NAMES[varied]}; held: {held_text}."
    boxes = (f"Boxes pool robots x seeds ({robots} robots of {runs} runs); whiskers 1.5 IQR, "
             "outliers not drawn.")
    if group == "time_per_task":
        return (f"{head} Left: the share of the run each robot spent in each of the thesis's six "
                "tasks; right: in the near and the far half of the arena (the thesis's zone "
                "time). Terminated (parked once every cell is visited) is not one of the thesis's "
                f"tasks and is left out. {boxes}")
    if group == "throughput":
        return (f"{head} Left panels: the units deposited at the sink so far, by role, against "
                f"time; the line is the median over the {runs} runs of each level, the band their "
                "interquartile range. Right: each run's total by role, one box per role and "
                "level (whiskers 1.5 IQR).")
    if group == "recharges":
        return (f"{head} {boxes} Dots: every robot (whole numbers; the dots of a level are "
                "spread sideways only). Red line: the mean. Above: the share of robots that "
                "never recharged.")
    return f"{head} {boxes}"


def _filter(df: pl.DataFrame, held: dict) -> pl.DataFrame:
    for k, v in held.items():
        df = df.filter(pl.col(f"cfg:{GRID_PARAMS[k]}") == v)
    return df


def slices(m: Measured, out: Path) -> list[Slice]:
    res = []
    for group, (cols, figs, table) in FIGURES.items():
        for varied, held in table.items():
            key = GRID_PARAMS[varied]
            robots = _filter(m.robots, held)
            runs = _filter(m.runs, held)
            levels = sorted(set(robots[f"cfg:{key}"].to_list()) if robots.height else set(),
                            key=level_key)
            if len(levels) < 2:
                have = ", ".join(levels) or "no runs"
                why = (f"needs >= 2 levels of {NAMES[varied]} with "
                       f"{', '.join(f'{NAMES[k]}={v}' for k, v in held.items())}; found {have}")
                res.append(Slice(group, varied, held, cols, figs, None, None, why, [],
                                 _number(figs, varied)))
                continue
            series = None if m.throughput is None else m.throughput.filter(
                pl.col("path").is_in(runs["path"].implode()))
            sub = Measured(robots, runs, [], m.config_keys, series)
            summary, tests = compare(sub, [key], metrics=cols, scopes=("robot",))
            summary = summary.filter(pl.col("scope") == "robot", pl.col("metric").is_in(cols))
            tests = tests.filter(pl.col("scope") == "robot", pl.col("metric").is_in(cols))
            number = _number(figs, varied)
            text = caption(group, number, varied, held, robots.height, runs.height)
            stem = out / f"fig_{number.replace('.', '_')}_{group}_vs_{NAMES[varied]}"
            files = _draw(group, sub, key, levels, stem)
            res.append(Slice(group, varied, held, cols, figs, summary, tests, "", files, number,
                             text))
    return res


def invariants(m: Measured) -> pl.DataFrame:
    r = m.runs
    low = r["min_battery"].min()  # None when no run has a tick (a recording cut before one)
    return pl.DataFrame({
        "runs": [r.height],
        "completed": [int((r["outcome"] == "completed").sum())],
        "timeout": [int((r["outcome"] == "timeout").sum())],
        "other outcome": [int((~r["outcome"].is_in(["completed", "timeout"])).sum())],
        "incomplete files": [int((~r["complete"]).sum())],
        "runs with dead robots": [int((r["dead_robots"] > 0).sum())],
        "dead robots": [int(r["dead_robots"].sum())],
        "units lost": [int(r["units_lost"].sum())],
        "units deposited": [int(r["units_deposited"].sum())],
        "stuck events": [int(r["stuck_events"].sum())],
        "min battery": [None if low is None else float(low)],
    })


RELAY_KEYS = ("comm.range", "comm.persist", "task.strategy")


def relay_sections(m: Measured, out: Path) -> list[Block]:
    """The relay funnel against each thesis parameter the runs vary, and the relay-reach
    experiment (range x persistence x strategy) when the runs vary those."""
    from swarmlog.metrics.funnel_plot import funnel_figure, funnel_table
    doc = [Block("h2", "The relay funnel"),
           Block("p", "What share of the relay requests got how far, pooled over each group's "
                      "runs (every request counts once), the whiskers the interquartile range "
                      "of the same share over the runs; below, the share of the units that "
                      "relayers deposited.")]
    for name, key in (("strategy", "task.strategy"), ("robots", "robots.count"),
                      ("timeout", "task.timeout"), ("energy", "energy.level")):
        if len(levels(m, key)) < 2:
            continue
        runs, order = with_groups(m.runs, [key])
        files = funnel_figure(runs, order, out / f"funnel_vs_{name}" / "relay_funnel")
        doc.append(Block("fig", f"The relay funnel against {name}, all runs of each level.", files))
    if all(len(levels(m, k)) >= 2 for k in RELAY_KEYS[:2]):
        runs, order = with_groups(m.runs, list(RELAY_KEYS))
        files = funnel_figure(runs, order, out / "relay_reach" / "relay_funnel")
        doc += [Block("h2", "Relay reach (radio range, persistence, strategy)"),
                Block("fig", "The relay funnel of each radio range, persistence and strategy.",
                      files), Block("table", df=funnel_table(runs, order))]
    return doc


def run_groups(m: Measured) -> pl.DataFrame:
    """Every group of runs that differ only by seed: its config hash (the seed left out), the
    values of the varied parameters, runs, outcomes and the swarmlog version that wrote them."""
    varied = [c for c in m.runs.columns if c.startswith("cfg:") and c not in
              ("cfg:run.seed", "cfg:seed") and m.runs[c].n_unique() > 1]
    cols = ["group_hash", *varied]
    g = m.runs.group_by(cols, maintain_order=True).agg(
        pl.len().alias("runs"), (pl.col("outcome") == "completed").sum().alias("completed"),
        pl.col("swarmlog_version").unique().sort().str.join(", ").alias("swarmlog"))
    return g.sort(cols).rename({c: c.removeprefix("cfg:") for c in varied})


def summary_table(summary: pl.DataFrame) -> pl.DataFrame:
    """compare()'s rows as the report shows them: the metric named with its unit."""
    return (summary.with_columns(pl.col("metric").map_elements(metric_name, return_dtype=pl.String))
            .select("metric", "group", "n", "median", "iqr", "mean", "runs", "run_median")
            .rename({"n": "robots" if "robot" in set(summary["scope"]) else "n",
                     "run_median": "median over runs"}))


def _slice_blocks(s: Slice) -> list[Block]:
    held = ", ".join(f"{NAMES[k]} {v}" for k, v in s.held.items())
    doc = [Block("h2", f"Figure {s.number}: {s.title}"), Block("p", f"Held: {held}.")]
    if s.missing:
        return doc + [Block("p", f"Missing slice: {s.missing}.")]
    items = [describe_test(t) for t in s.tests.iter_rows(named=True)]
    return doc + [Block("fig", s.caption, s.files), Block("table", df=summary_table(s.summary)),
                  Block("list", items=items)]


INTRO = ("Every number below is computed from the recordings alone (`swarmlog metrics`). Boxes "
         "and the medians of the tables are over robots x seeds, as the thesis's figures pool "
         "them. Tests are over runs, the replicates: a robot metric is first reduced to its "
         "run's median over robots (the tables' \"median over runs\" is the median of those); "
         "two-sided Mann-Whitney U (2 groups) or Kruskal-Wallis (more), p-values Holm-corrected "
         "over the metrics of a figure, significant at p < 0.05. The effect is the "
         "Hodges-Lehmann shift of the last level over the first (a positive shift: higher at "
         "the last level) with its 95% interval; \"no difference found\" when the interval "
         "spans zero, \"not significant after Holm\" on a direction the corrected p does "
         "not carry, \"too few runs for an interval\" when there are too few runs for one.")


def _inputs(items) -> list[Path]:
    """The recordings a report reads, checked before anything is written."""
    paths = expand_paths(items)
    if not paths:
        where = ", ".join(str(p) for p in items)
        raise SwarmlogError(f"no recordings (*.mcap) in {where}")
    return paths


def report(items, out: str | Path, jobs: int = 2, progress=None) -> Path:
    """report.md and report.html (self-contained) with the thesis's figure set, the relay
    funnel, the invariants and every run group, from a folder of recordings."""
    out = Path(out)
    paths = _inputs(items)
    if out.exists() and not out.is_dir():
        raise SwarmlogError(f"{out}: exists and is not a folder")
    why = cannot_write(out)
    if why:
        raise SwarmlogError(f"{out}: cannot write the report there ({why})")
    with pool(jobs, len(paths)) as ex:  # one pool measures, then writes the figures
        m = measure(paths, jobs=jobs, progress=progress, executor=ex)
        out.mkdir(parents=True, exist_ok=True)
        with died_as_error(), figures.rendering(ex):
            doc = _document(m, out)
    (out / "report.html").write_text(render_html(doc, "swarmlog report"), encoding="utf-8")
    path = out / "report.md"
    path.write_text(render_md(doc, out), encoding="utf-8")
    return path


def _document(m: Measured, out: Path) -> list[Block]:
    """The report's blocks, its figures saved into `out` as they are drawn."""
    versions = ", ".join(sorted(set(m.runs["swarmlog_version"].to_list())))
    doc = [Block("h1", "swarmlog report"),
           Block("p", f"{m.runs.height} recordings, written by swarmlog {versions}. {INTRO}"),
           Block("h2", "Invariants over all runs"), Block("table", df=invariants(m))]
    if m.errors:
        doc.append(Block("list", items=[f"unreadable: {p}: {e}" for p, e in m.errors]))
    for s in slices(m, out):
        doc += _slice_blocks(s)
    doc += findings_sections(m)
    doc += relay_sections(m, out)
    doc += future_sections(m, out)
    doc += controller_sections(m, out)
    doc += [Block("h2", "Run groups"),
            Block("p", "Runs that differ only by their seed, with the hash of their config "
                       "without the seed."), Block("table", df=run_groups(m))]
    return doc
