"""The thesis's figure set from a folder of recordings (SPEC section 9), through metrics only."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import polars as pl

from swarmlog.metrics.api import Measured, measure
from swarmlog.metrics.compare import box_plots, compare, level_key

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
                res.append(Slice(group, varied, held, cols, figs, None, None, why, []))
                continue
            sub = Measured(robots, runs, [], m.config_keys)
            summary, tests = compare(sub, [key], metrics=cols, scopes=("robot",))
            summary = summary.filter(pl.col("scope") == "robot", pl.col("metric").is_in(cols))
            tests = tests.filter(pl.col("scope") == "robot", pl.col("metric").is_in(cols))
            stem = out / f"{group}_vs_{NAMES[varied]}"
            files = box_plots(sub, [key], stem, metrics=cols)
            res.append(Slice(group, varied, held, cols, figs, summary, tests, "", files))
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


def _varied(m: Measured, key: str) -> list[str]:
    col = f"cfg:{key}"
    return sorted(set(m.runs[col].to_list()), key=level_key) if col in m.runs.columns else []


def relay_sections(m: Measured, out: Path) -> list[str]:
    """The relay funnel against each thesis parameter the runs vary, and the relay-reach
    experiment (range x persistence x strategy) when the runs vary those."""
    from swarmlog.metrics.compare import funnel_plot
    from swarmlog.metrics.funnel_plot import funnel_table
    md = ["## The relay funnel", "",
          "What share of the relay requests got how far, pooled over each group's runs (every "
          "request counts once); the last row is the share of the units that relayers deposited.", ""]
    for name, key in (("strategy", "task.strategy"), ("robots", "robots.count"),
                      ("timeout", "task.timeout"), ("energy", "energy.level")):
        if len(_varied(m, key)) < 2:
            continue
        files = funnel_plot(m, [key], out / f"funnel_vs_{name}", f"relay funnel vs {name}")
        md += [f"![relay funnel vs {name}]({files[0].relative_to(out)})", ""]
    if all(len(_varied(m, k)) >= 2 for k in RELAY_KEYS[:2]):
        keys = list(RELAY_KEYS)
        files = funnel_plot(m, keys, out / "relay_reach", "relay reach: range x persistence x strategy")
        runs = m.runs.with_columns(pl.concat_str([pl.col(f"cfg:{k}") for k in keys],
                                                 separator=" / ").alias("g"))
        table = funnel_table(runs, runs["g"])
        table = table[sorted(range(table.height), key=lambda k: [
            level_key(v) for v in table["group"][k].split(" / ")])]
        md += ["## Relay reach (comm.range / comm.persist / task.strategy)", "",
               f"![relay reach]({files[0].relative_to(out)})", "", _md_table(table), ""]
    return md


def _md_table(df: pl.DataFrame) -> str:
    cols = df.columns
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in df.iter_rows():
        lines.append("| " + " | ".join(f"{v:.4g}" if isinstance(v, float) else str(v) for v in row) + " |")
    return "\n".join(lines)


def report(items, out: str | Path, jobs: int = 2, progress=None) -> Path:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    m = measure(items, jobs=jobs, progress=progress)
    sl = slices(m, out)
    md = ["# swarmlog report", "",
          f"{m.runs.height} recordings; every number below is computed from the recordings alone "
          "(`swarmlog metrics`). Boxes and medians are over robots x seeds, as the thesis's "
          "figures pool them. Tests are over runs, the replicates: a robot metric is first "
          "reduced to its run's median over robots; two-sided Mann-Whitney U (2 groups) or "
          "Kruskal-Wallis (more), p-values Holm-corrected over the metrics of a slice, "
          "significant at p < 0.05; the effect is the Hodges-Lehmann shift of the highest "
          "group over the lowest with its 95% interval, and \"no difference found\" when "
          "the interval spans zero.", "",
          "## Invariants over all runs", "", _md_table(invariants(m)), ""]
    if m.errors:
        md += ["Unreadable files:", ""] + [f"- {p}: {e}" for p, e in m.errors] + [""]
    for s in sl:
        held = ", ".join(f"{NAMES[k]}={v}" for k, v in s.held.items())
        md += [f"## {s.group.replace('_', ' ')} vs {NAMES[s.varied]} (thesis figures {s.figures})", "",
               f"Held: {held}.", ""]
        if s.missing:
            md += [f"**Missing slice**: {s.missing}.", ""]
            continue
        for f in s.files:
            if f.suffix == ".png":
                md.append(f"![{f.stem}]({f.relative_to(out)})")
        md.append("")
        tab = s.summary.select("metric", "group", "n", "median", "iqr", "mean")
        md += [_md_table(tab), ""]
        for t in s.tests.iter_rows(named=True):
            p = t["p_value"]
            md.append(f"- {t['metric']}: {t['test']} over {t['runs']} runs, p = {p:.3g} "
                      f"(Holm {t['p_holm']:.3g}); shift {t['shift']:.3g} "
                      f"[{t['ci_low']:.3g}, {t['ci_high']:.3g}]: {t['verdict']}; {t['direction']}"
                      if p is not None else f"- {t['metric']}: no test")
        md.append("")
    md += relay_sections(m, out)
    path = out / "report.md"
    path.write_text("\n".join(md), encoding="utf-8")
    return path
