"""Comparing experiment groups: medians, IQR, means, a rank test, and box plots."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl

from swarmlog import SwarmlogError
from swarmlog.levels import LEVEL_ORDER
from swarmlog.metrics import stats
from swarmlog.metrics.api import Measured
from swarmlog.metrics.compute import ROBOT_METRICS, RUN_METRICS
from swarmlog.metrics.labels import group_name, metric_name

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


def group_values(df: pl.DataFrame, keys: list[str]) -> list[tuple[str, ...]]:
    """The groups of runs (tuples of the keys' values) in level order: named levels in the
    thesis's order, numbers by value, key by key."""
    vals = set(zip(*(df[f"cfg:{k}"].cast(pl.String).to_list() for k in keys), strict=True))
    return sorted(vals, key=lambda t: [level_key(v) for v in t])


def with_groups(df: pl.DataFrame, keys: list[str], column: str = "group") -> tuple[pl.DataFrame, list[str]]:
    """`df` with a column naming each row's group of runs (`strategy 0 (max energy)`,
    `energy emin, robots 14`), and the group names in level order (`group_values`)."""
    vals = list(zip(*(df[f"cfg:{k}"].cast(pl.String).to_list() for k in keys), strict=True))
    names = {t: group_name(keys, t) for t in group_values(df, keys)}
    return (df.with_columns(pl.Series(column, [names[t] for t in vals], dtype=pl.String)),
            list(names.values()))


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


def finite(df: pl.DataFrame, metric: str) -> np.ndarray:
    v = df[metric].drop_nulls().cast(pl.Float64).to_numpy()
    return v[np.isfinite(v)]


def _samples(m: Measured, keys: list[str], metrics: tuple[str, ...] | None = None):
    """(scope, metric, groups, samples) for every metric some run has a value of: one finite
    float array per group, groups in level order."""
    for scope, df, names in (("robot", m.robots, ROBOT_METRICS), ("run", m.runs, RUN_METRICS)):
        df, groups = with_groups(df, keys)
        for metric in names:
            if metric not in df.columns or (metrics is not None and metric not in metrics):
                continue
            samples = [finite(df.filter(pl.col("group") == g), metric) for g in groups]
            if any(len(v) for v in samples):
                yield scope, metric, groups, samples


def per_run(df: pl.DataFrame, metric: str, groups: list[str], column: str = "group",
            mean: bool = False) -> list[np.ndarray]:
    """One value per run and group (the groups named in `column`): a robot metric reduced to
    the median over the run's robots (its mean with `mean`, for a count of a few)."""
    agg = (df.select(column, "path", pl.col(metric).cast(pl.Float64))
           .drop_nulls().filter(pl.col(metric).is_finite())
           .group_by(column, "path").agg(pl.col(metric).mean() if mean else pl.col(metric).median()))
    return [np.sort(agg.filter(pl.col(column) == g)[metric].to_numpy()) for g in groups]


def compare(m: Measured, keys: list[str], metrics: tuple[str, ...] | None = None,
            scopes: tuple[str, ...] = ("robot", "run")) -> tuple[pl.DataFrame, pl.DataFrame]:
    """Per metric and group: n, median, q1, q3, iqr, mean (robot metrics over robots x seeds,
    as the boxes show them) and run_median (the median over the group's runs of what the test
    compares); and per metric the test at the unit of replication, the run (metrics/stats.py):
    rank test, Holm-corrected p (over the metrics compared in this call: all, or `metrics` of
    `scopes`), the Hodges-Lehmann shift of the last group over the first with its interval,
    and the verdict. Metrics no run has a value of are left out."""
    rows, tests = [], []
    robots, _ = with_groups(m.robots, keys)
    for scope, metric, groups, samples in _samples(m, keys, metrics):
        if scope not in scopes:
            continue
        runs = per_run(robots, metric, groups) if scope == "robot" else samples
        for g, v, r in zip(groups, samples, runs, strict=True):
            q1, med, q3 = (np.percentile(v, [25, 50, 75]) if len(v) else (np.nan,) * 3)
            rows.append({"scope": scope, "metric": metric, "group": g, "n": len(v),
                         "median": float(med), "q1": float(q1), "q3": float(q3),
                         "iqr": float(q3 - q1), "mean": float(v.mean()) if len(v) else np.nan,
                         "runs": len(r), "run_median": float(np.median(r)) if len(r) else np.nan})
        tests.append(_test(scope, metric, groups, runs))
    return pl.DataFrame(rows), pl.DataFrame(holm_corrected(tests))


def holm_corrected(tests: list[dict]) -> list[dict]:
    """Holm over these tests' p-values, one family: each test's p_holm, whether it is
    significant, and its verdict, which reads the corrected p (metrics/stats.py verdict), set
    together. A report section that corrects over a family of its own calls this on it."""
    for t, ph in zip(tests, stats.holm([t["p_value"] for t in tests]), strict=True):
        t["p_holm"] = ph
        t["significant"] = bool(ph is not None and ph < stats.ALPHA)
        t["verdict"] = stats.verdict(t["shift"], t["ci_low"], t["ci_high"], ph)
    return tests


def _test(scope: str, metric: str, groups: list[str], runs: list[np.ndarray]) -> dict:
    test, p = stats.rank_test(runs)
    shift = lo = hi = np.nan
    if len(groups) >= 2:
        shift, lo, hi = stats.shift_interval(runs[0], runs[-1])
    return {"scope": scope, "metric": metric, "groups": len(groups),
            "unit": "run (median over its robots)" if scope == "robot" else "run",
            "runs": int(sum(len(r) for r in runs)), "test": test, "p_value": p,
            "shift": shift, "ci_low": lo, "ci_high": hi,
            "direction": f"{groups[-1]} vs {groups[0]}" if len(groups) >= 2 else ""}


def describe_test(t: dict) -> str:
    """A test row in one sentence: test, runs, p (Holm), the shift of the last group over the
    first with its interval, and the verdict (metrics/stats.py's convention)."""
    p, name = t["p_value"], metric_name(t["metric"])
    if p is None:
        return f"{name}: no test (fewer than two groups with values)"
    shift = f"shift {t['shift']:+.3g}"
    if t["verdict"] == stats.TOO_FEW:
        interval = f"{shift} ({stats.TOO_FEW})"
    else:
        interval = f"{shift} [{t['ci_low']:+.3g}, {t['ci_high']:+.3g}]: {t['verdict']}"
    return (f"{name}: {t['test']} over {t['runs']} runs, p = {p:.3g} (Holm "
            f"{t['p_holm']:.3g}); {t['direction']}: {interval}")


def funnel_plot(m: Measured, keys: list[str], out: Path) -> list[Path]:
    """The relay funnel of each group (metrics/funnel_plot.py), groups in level order."""
    from swarmlog.metrics.funnel_plot import funnel_figure
    runs, order = with_groups(m.runs, keys)
    return funnel_figure(runs, order, out / "relay_funnel")


def thesis_figures(m: Measured, keys: list[str], out: Path) -> list[Path]:
    """The report's four thesis figures (metrics/figures.py) with the compared groups as the
    levels: distance, time per task, throughput by role over time, recharges."""
    from swarmlog.metrics import figures
    robots, _ = with_groups(m.robots, keys, "cfg:group")
    runs, groups = with_groups(m.runs, keys, "cfg:group")
    out.mkdir(parents=True, exist_ok=True)
    return [*figures.distance(robots, "group", groups, out / "distance"),
            *figures.time_per_task(robots, "group", groups, out / "time_per_task"),
            *figures.throughput(robots, runs, m.throughput, "group", groups, out / "throughput"),
            *figures.recharges(robots, "group", groups, out / "recharges")]


def box_plots(m: Measured, keys: list[str], out: Path,
              metrics: tuple[str, ...] | None = None) -> list[Path]:
    """One box plot per metric that has values, one box per group (PNG and SVG), the metric
    named with its unit: per robot (robots x seeds pooled) or per run."""
    from swarmlog.metrics.figures import boxes, plt_agg, save_figure
    from swarmlog.metrics.labels import axis_name
    plt = plt_agg()
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for scope, metric, groups, data in _samples(m, keys, metrics):
        fig, ax = plt.subplots(figsize=(max(4.5, 1.5 * len(groups) + 2), 4))
        boxes(ax, data, range(len(groups)), (120, 120, 120))
        for i, d in enumerate(data):
            if len(d):
                ax.plot([i - 0.3, i + 0.3], [d.mean()] * 2, color=(0.78, 0.12, 0.12), linewidth=1)
        long = max(len(g) for g in groups) > 14
        ax.set_xticks(range(len(groups)), groups, fontsize=8, rotation=20 if long else 0,
                      ha="right" if long else "center")
        ax.set_xlabel(" / ".join(axis_name(k) for k in keys))
        ax.set_ylabel(metric_name(metric, scope))
        written += save_figure(fig, out / f"{scope}_{metric}")
    return written


def plot_comparison(m: Measured, keys: list[str], out: Path) -> list[Path]:
    """Every figure of a comparison: the four thesis figures and the relay funnel in `out`,
    a box plot of every other metric in `out/every_metric`."""
    return (thesis_figures(m, keys, out) + funnel_plot(m, keys, out)
            + box_plots(m, keys, out / "every_metric"))
