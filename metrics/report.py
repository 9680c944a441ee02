"""The thesis's figure set from a folder of recordings (SPEC section 9), through metrics only."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import polars as pl

from swarmlog.metrics import figures
from swarmlog.metrics.api import Measured, measure
from swarmlog.metrics.compare import compare, level_key, levels
from swarmlog.metrics.report_doc import Block, render_html, render_md
from swarmlog.metrics.report_future import future_sections

PARAMS = {"T": "task.timeout", "E": "energy.level", "N": "robots.count", "S": "task.strategy"}
NAMES = {"T": "timeout", "E": "energy", "N": "robots", "S": "strategy"}

FIGURES = {  # metric group -> (columns, thesis figures, {varied: held})
    "distance": (("distance",), "4.4-4.7", {
        "T": {"E": "emin", "N": "20", "S": "1"}, "E": {"T": "tmin", "N": "14", "S": "0"},
        "N": {"E": "2emin", "T": "2tmin", "S": "0"}, "S": {"E": "emin", "T": "tmin", "N": "10"}}),
    "time_per_task": (("time_gatherer_s", "time_relayer_s", "time_exchange_s", "time_idle_s",
                       "time_recharge_s", "time_deposition_s"), "4.8-4.11", {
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


def _draw(group: str, sub: Measured, key: str, levels: list[str], stem: Path, caption: str):
    if group == "distance":
        return figures.distance(sub.robots, key, levels, stem, caption)
    if group == "time_per_task":
        return figures.time_per_task(sub.robots, key, levels, stem, caption)
    if group == "throughput":
        return figures.throughput(sub.robots, sub.runs, sub.throughput, key, levels, stem, caption)
    return figures.recharges(sub.robots, key, levels, stem, caption)


def _filter(df: pl.DataFrame, held: dict) -> pl.DataFrame:
    for k, v in held.items():
        df = df.filter(pl.col(f"cfg:{PARAMS[k]}") == v)
    return df


def slices(m: Measured, out: Path) -> list[Slice]:
    res = []
    for group, (cols, figs, table) in FIGURES.items():
        for varied, held in table.items():
            key = PARAMS[varied]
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
            held_text = ", ".join(f"{NAMES[k]} {v}" for k, v in held.items())
            caption = (f"Thesis figure {number}: {TITLES[group]} against {NAMES[varied]}; held: "
                       f"{held_text}. Boxes pool robots x seeds ({robots.height} robots of "
                       f"{runs.height} runs; whiskers 1.5 IQR, outliers not drawn); tests are "
                       "over runs (report text).")
            stem = out / f"fig_{number.replace('.', '_')}_{group}_vs_{NAMES[varied]}"
            files = _draw(group, sub, key, levels, stem, caption)
            res.append(Slice(group, varied, held, cols, figs, summary, tests, "", files, number,
                             caption))
    return res


def invariants(m: Measured) -> pl.DataFrame:
    r = m.runs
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
        "min battery": [float(r["min_battery"].min())],
    })


RELAY_KEYS = ("comm.range", "comm.persist", "task.strategy")


def relay_sections(m: Measured, out: Path) -> list[Block]:
    """The relay funnel against each thesis parameter the runs vary, and the relay-reach
    experiment (range x persistence x strategy) when the runs vary those."""
    from swarmlog.metrics.compare import funnel_plot
    from swarmlog.metrics.funnel_plot import funnel_table
    doc = [Block("h2", "The relay funnel"),
           Block("p", "What share of the relay requests got how far, pooled over each group's "
                      "runs (every request counts once); the last row is the share of the units "
                      "that relayers deposited.")]
    for name, key in (("strategy", "task.strategy"), ("robots", "robots.count"),
                      ("timeout", "task.timeout"), ("energy", "energy.level")):
        if len(levels(m, key)) < 2:
            continue
        files = funnel_plot(m, [key], out / f"funnel_vs_{name}", f"relay funnel vs {name}")
        doc.append(Block("fig", f"The relay funnel against {name}, all runs of each level.", files))
    if all(len(levels(m, k)) >= 2 for k in RELAY_KEYS[:2]):
        keys = list(RELAY_KEYS)
        files = funnel_plot(m, keys, out / "relay_reach", "relay reach: range x persistence x strategy")
        runs = m.runs.with_columns(pl.concat_str([pl.col(f"cfg:{k}") for k in keys],
                                                 separator=" / ").alias("g"))
        table = funnel_table(runs, runs["g"])
        table = table[sorted(range(table.height), key=lambda k: [
            level_key(v) for v in table["group"][k].split(" / ")])]
        doc += [Block("h2", "Relay reach (comm.range / comm.persist / task.strategy)"),
                Block("fig", "The relay funnel of each radio range, persistence and strategy.",
                      files), Block("table", df=table)]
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


def _slice_blocks(s: Slice) -> list[Block]:
    held = ", ".join(f"{NAMES[k]} {v}" for k, v in s.held.items())
    doc = [Block("h2", f"Figure {s.number}: {s.title}"), Block("p", f"Held: {held}.")]
    if s.missing:
        return doc + [Block("p", f"Missing slice: {s.missing}.")]
    tab = s.summary.select("metric", "group", "n", "median", "iqr", "mean")
    items = []
    for t in s.tests.iter_rows(named=True):
        p = t["p_value"]
        items.append(f"{t['metric']}: {t['test']} over {t['runs']} runs, p = {p:.3g} "
                     f"(Holm {t['p_holm']:.3g}); shift {t['shift']:.3g} "
                     f"[{t['ci_low']:.3g}, {t['ci_high']:.3g}]: {t['verdict']}; {t['direction']}"
                     if p is not None else f"{t['metric']}: no test")
    return doc + [Block("fig", s.caption, s.files), Block("table", df=tab), Block("list", items=items)]


INTRO = ("Every number below is computed from the recordings alone (`swarmlog metrics`). Boxes "
         "and medians are over robots x seeds, as the thesis's figures pool them. Tests are over "
         "runs, the replicates: a robot metric is first reduced to its run's median over robots; "
         "two-sided Mann-Whitney U (2 groups) or Kruskal-Wallis (more), p-values Holm-corrected "
         "over the metrics of a figure, significant at p < 0.05; the effect is the "
         "Hodges-Lehmann shift of the highest group over the lowest with its 95% interval, and "
         "\"no difference found\" when the interval spans zero.")


def report(items, out: str | Path, jobs: int = 2, progress=None) -> Path:
    """report.md and report.html (self-contained) with the thesis's figure set, the relay
    funnel, the invariants and every run group, from a folder of recordings."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    m = measure(items, jobs=jobs, progress=progress)
    versions = ", ".join(sorted(set(m.runs["swarmlog_version"].to_list())))
    doc = [Block("h1", "swarmlog report"),
           Block("p", f"{m.runs.height} recordings, written by swarmlog {versions}. {INTRO}"),
           Block("h2", "Invariants over all runs"), Block("table", df=invariants(m))]
    if m.errors:
        doc.append(Block("list", items=[f"unreadable: {p}: {e}" for p, e in m.errors]))
    for s in slices(m, out):
        doc += _slice_blocks(s)
    doc += relay_sections(m, out)
    doc += future_sections(m, out)
    doc += [Block("h2", "Run groups"),
            Block("p", "Runs that differ only by their seed, with the hash of their config "
                       "without the seed."), Block("table", df=run_groups(m))]
    (out / "report.html").write_text(render_html(doc, "swarmlog report"), encoding="utf-8")
    path = out / "report.md"
    path.write_text(render_md(doc, out), encoding="utf-8")
    return path
