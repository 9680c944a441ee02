"""Comparing experiment groups: medians, IQR, means, a rank test, and box plots."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl

from swarmlog import SwarmlogError
from swarmlog.metrics import stats
from swarmlog.metrics.api import Measured
from swarmlog.metrics.compute import ROBOT_METRICS, RUN_METRICS

ALIASES = {"strategy": "task.strategy", "timeout": "task.timeout", "energy": "energy.level",
           "n": "robots.count", "N": "robots.count", "robots": "robots.count"}


def resolve_keys(spec: str, m: Measured) -> list[str]:
    keys = []
    for raw in [k.strip() for k in spec.split(",") if k.strip()]:
        key = ALIASES.get(raw, raw)
        if key not in m.config_keys:
            shown = ", ".join(sorted(set(ALIASES) | set(m.config_keys)))
            raise SwarmlogError(f"--compare: unknown key {raw!r}; keys available: {shown}")
        keys.append(key)
    if not keys:
        raise SwarmlogError("--compare needs at least one key, e.g. --compare strategy")
    return keys


def _group_label(df: pl.DataFrame, keys: list[str]) -> pl.Expr:
    parts = []
    for k in keys:
        parts += [pl.lit(f"{k.split('.')[-1]}="), pl.col(f"cfg:{k}")]
        parts.append(pl.lit(" "))
    return pl.concat_str(parts[:-1]).alias("group")


LEVEL_ORDER = {"emin": 0, "2emin": 1, "emax": 2, "tmin": 0, "2tmin": 1, "tmax": 2}


def level_key(value: str) -> tuple:
    """Sort key of one config value: numbers by value, named levels in the thesis's order."""
    try:
        return (0, float(value), "")
    except ValueError:
        return (1, LEVEL_ORDER.get(value, 99), value)


def levels(m: Measured, key: str) -> list[str]:
    """The values a config key takes over the runs, in level order ([] if no run has it)."""
    col = f"cfg:{key}"
    if col not in m.runs.columns:
        return []
    return sorted(set(m.runs[col].drop_nulls().to_list()), key=level_key)


def _sort_key(label: str) -> list[tuple]:
    return [level_key(part.split("=", 1)[-1]) for part in label.split(" ")]


def _samples(m: Measured, keys: list[str], metrics: tuple[str, ...] | None = None):
    """(scope, metric, groups, samples) for every metric present: one finite float array per
    group, groups in level order."""
    for scope, df, names in (("robot", m.robots, ROBOT_METRICS), ("run", m.runs, RUN_METRICS)):
        df = df.with_columns(_group_label(df, keys))
        groups = sorted(df["group"].unique().to_list(), key=_sort_key)
        for metric in names:
            if metric not in df.columns or (metrics is not None and metric not in metrics):
                continue
            samples = []
            for g in groups:
                v = df.filter(pl.col("group") == g)[metric].drop_nulls().cast(pl.Float64).to_numpy()
                samples.append(v[np.isfinite(v)])
            yield scope, metric, groups, samples


def _per_run(df: pl.DataFrame, metric: str, groups: list[str]) -> list[np.ndarray]:
    """One value per run and group: the median over the run's robots (robot metrics)."""
    agg = (df.select("group", "path", pl.col(metric).cast(pl.Float64))
           .drop_nulls().filter(pl.col(metric).is_finite())
           .group_by("group", "path").agg(pl.col(metric).median()))
    return [np.sort(agg.filter(pl.col("group") == g)[metric].to_numpy()) for g in groups]


def compare(m: Measured, keys: list[str], metrics: tuple[str, ...] | None = None,
            scopes: tuple[str, ...] = ("robot", "run")) -> tuple[pl.DataFrame, pl.DataFrame]:
    """Per metric and group: n, median, q1, q3, iqr, mean (robot metrics over robots x seeds,
    as the boxes show them); and per metric the test at the unit of replication, the run
    (metrics/stats.py): rank test, Holm-corrected p (over the metrics compared in this call:
    all, or `metrics` of `scopes`), Hodges-Lehmann shift with its interval."""
    rows, tests = [], []
    frames = {"robot": m.robots.with_columns(_group_label(m.robots, keys)),
              "run": m.runs.with_columns(_group_label(m.runs, keys))}
    for scope, metric, groups, samples in _samples(m, keys, metrics):
        if scope not in scopes:
            continue
        for g, v in zip(groups, samples, strict=True):
            q1, med, q3 = (np.percentile(v, [25, 50, 75]) if len(v) else (np.nan,) * 3)
            rows.append({"scope": scope, "metric": metric, "group": g, "n": len(v),
                         "median": float(med), "q1": float(q1), "q3": float(q3),
                         "iqr": float(q3 - q1), "mean": float(v.mean()) if len(v) else np.nan})
        runs = _per_run(frames["robot"], metric, groups) if scope == "robot" else samples
        tests.append(_test(scope, metric, groups, runs))
    for t, ph in zip(tests, stats.holm([t["p_value"] for t in tests]), strict=True):
        t["p_holm"] = ph
        t["significant"] = bool(ph is not None and ph < stats.ALPHA)
    return pl.DataFrame(rows), pl.DataFrame(tests)


def _test(scope: str, metric: str, groups: list[str], runs: list[np.ndarray]) -> dict:
    test, p = stats.rank_test(runs)
    meds = [float(np.median(s)) if len(s) else np.nan for s in runs]
    shift = lo = hi = np.nan
    direction = ""
    if len(groups) >= 2 and not np.all(np.isnan(meds)):
        ih, il = int(np.nanargmax(meds)), int(np.nanargmin(meds))
        if meds[ih] == meds[il]:
            direction, (ih, il) = "equal medians", (len(groups) - 1, 0)
        else:
            direction = f"highest: {groups[ih]}; lowest: {groups[il]}"
        shift, lo, hi = stats.shift_interval(runs[il], runs[ih])
    return {"scope": scope, "metric": metric, "groups": len(groups),
            "unit": "run (median over its robots)" if scope == "robot" else "run",
            "runs": int(sum(len(r) for r in runs)), "test": test, "p_value": p,
            "shift": shift, "ci_low": lo, "ci_high": hi, "verdict": stats.verdict(lo, hi),
            "direction": direction}


def funnel_plot(m: Measured, keys: list[str], out: Path, title: str = "relay funnel") -> list[Path]:
    """The relay funnel of each group (metrics/funnel_plot.py), groups in level order."""
    from swarmlog.metrics.funnel_plot import funnel_figure, funnel_table
    runs = m.runs.with_columns(_group_label(m.runs, keys))
    order = sorted(runs["group"].unique().to_list(), key=_sort_key)
    runs = runs.sort(pl.col("group").replace_strict(order, list(range(len(order)))))
    table = funnel_table(runs, runs["group"])
    return funnel_figure(table, out / "relay_funnel", title,
                         "Pooled over each group's runs: every request counts once.")


def thesis_figures(m: Measured, keys: list[str], out: Path) -> list[Path]:
    """The report's four thesis figures (metrics/figures.py) with the compared groups as the
    levels: distance, time per task, throughput by role over time, recharges."""
    from swarmlog.metrics import figures
    robots = m.robots.with_columns(_group_label(m.robots, keys).alias("cfg:group"))
    runs = m.runs.with_columns(_group_label(m.runs, keys).alias("cfg:group"))
    groups = sorted(runs["cfg:group"].unique().to_list(), key=_sort_key)
    what = ", ".join(keys)
    note = (f"Groups by {what}; boxes pool robots x seeds ({robots.height} robots of "
            f"{runs.height} runs); tests are over runs (the comparison table).")
    out.mkdir(parents=True, exist_ok=True)
    return [*figures.distance(robots, "group", groups, out / "distance", f"Distance per robot. {note}"),
            *figures.time_per_task(robots, "group", groups, out / "time_per_task",
                                   f"Time per task, as shares of the run. {note}"),
            *figures.throughput(robots, runs, m.throughput, "group", groups, out / "throughput",
                                f"Data deposited at the sink by role, median and IQR over runs. {note}"),
            *figures.recharges(robots, "group", groups, out / "recharges",
                               f"Recharges per robot. {note}")]


def box_plots(m: Measured, keys: list[str], out: Path,
              metrics: tuple[str, ...] | None = None) -> list[Path]:
    """One box plot per metric, one box per group (PNG and SVG), like the thesis's figures."""
    from swarmlog.metrics.figures import plt_agg, save_figure
    plt = plt_agg()
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for scope, metric, groups, data in _samples(m, keys, metrics):
        fig, ax = plt.subplots(figsize=(max(4, 1.4 * len(groups) + 2), 4))
        ax.boxplot(data, tick_labels=groups, showmeans=True)
        ax.set_title(f"{metric} per {scope}" + (" (robots x seeds)" if scope == "robot" else " (seeds)"))
        ax.set_ylabel(metric)
        ax.tick_params(axis="x", labelrotation=20)
        written += save_figure(fig, out / f"{scope}_{metric}")
    return written
