"""The report's "Thesis allocation vs response threshold" section: the runs that vary the
controller (data/experiments/controllers.toml), compared at each energy level and swarm size
(the thesis's energy x N slices): completion, distance, deposits by role, recharges, idle time,
with the tests over runs (metrics/stats.py through compare())."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl

from swarmlog.metrics.api import Measured
from swarmlog.metrics.compare import compare, describe_test, holm_corrected, levels
from swarmlog.metrics.figures import boxes, plt_agg, save_figure
from swarmlog.metrics.labels import metric_name
from swarmlog.metrics.report_doc import Block

KEY, SLICES = "controller", ("energy.level", "robots.count")
METRICS = (("run", "completion_time_s"), ("robot", "distance"), ("run", "deposits_gatherer"),
           ("run", "deposits_relayer"), ("robot", "recharges"), ("robot", "time_idle_s"))
COLOURS = ((46, 134, 222), (238, 82, 83), (16, 172, 132), (150, 150, 150))
INTRO = ("The thesis's dynamic task allocation against Bonabeau, Theraulaz and Deneubourg's "
         "fixed response thresholds (docs/controllers.md): the same world, buffer, energy and "
         "relay protocol; a robot takes up relaying whenever it can serve an open request "
         "(thesis) or with probability s^2 / (s^2 + theta^2) (threshold). Medians [IQR]: run "
         "metrics one value per run, robot metrics over robots x seeds; tests over runs at each "
         "slice, p Holm-corrected over the slices of each metric; shift: the second controller over the "
         "first (its 95% interval in the list below), a difference only where the corrected p is "
         "under 0.05.")


def _figure(m: Measured, controllers: list[str], energy: str, sizes: list[str], path: Path) -> list[Path]:
    """One panel per metric: a box per controller at each swarm size, at one energy level."""
    plt = plt_agg()
    fig, axes = plt.subplots(2, 3, figsize=(11, 6.4), squeeze=False)
    k = len(controllers)
    for ax, (scope, col) in zip(axes.ravel(), METRICS, strict=True):
        frame = m.robots if scope == "robot" else m.runs
        for j, c in enumerate(controllers):
            data = []
            for n in sizes:
                v = frame.filter((pl.col("cfg:controller") == c) & (pl.col("cfg:energy.level") == energy)
                                 & (pl.col("cfg:robots.count") == n))[col].drop_nulls().cast(pl.Float64).to_numpy()
                data.append(v[np.isfinite(v)])
            boxes(ax, data, [i * (k + 1) + j for i in range(len(sizes))], COLOURS[j % len(COLOURS)], width=0.8)
            ax.bar([0], [0], color=tuple(x / 255 for x in COLOURS[j % len(COLOURS)]), label=c)
        ax.set_xticks([i * (k + 1) + (k - 1) / 2 for i in range(len(sizes))], [f"N={n}" for n in sizes])
        ax.set_title(metric_name(col, scope), fontsize=9)
    axes[0, 0].legend(fontsize=8, frameon=False)
    return save_figure(fig, path)


def _cell(row: dict) -> str:
    return f"{row['median']:.4g} [{row['q1']:.3g}-{row['q3']:.3g}]"


def controller_sections(m: Measured, out: Path) -> list[Block]:
    """The comparison, when the runs vary the controller; nothing otherwise."""
    controllers = levels(m, KEY)
    if len(controllers) < 2:
        return []
    energies, sizes = levels(m, SLICES[0]), levels(m, SLICES[1])
    doc = [Block("h2", f"Thesis allocation vs response threshold ({' vs '.join(controllers)})"),
           Block("p", INTRO)]
    rows, tests = [], []
    wanted = tuple(c for _, c in METRICS)
    for e in energies:
        for n in sizes:
            sub = m.where({SLICES[0]: e, SLICES[1]: n})
            if sub.runs.height == 0:
                continue
            summary, t = compare(sub, [KEY], metrics=wanted)
            for scope, col in METRICS:
                s = summary.filter((pl.col("metric") == col) & (pl.col("scope") == scope))
                tt = t.filter((pl.col("metric") == col) & (pl.col("scope") == scope))
                if not s.height or not tt.height:
                    continue
                row = {"energy": e, "robots": n, "metric": metric_name(col, scope)}
                for r in s.iter_rows(named=True):
                    row[r["group"]] = _cell(r)
                test = tt.row(0, named=True)
                tests.append(test | {"energy": e, "robots": n})
                rows.append(row)
    for _, col in METRICS:  # Holm over the slices of each metric: one family a metric
        holm_corrected([t for t in tests if t["metric"] == col])
    for row, test in zip(rows, tests, strict=True):
        row["p (Holm)"] = test["p_holm"] if test["p_holm"] is not None else np.nan
        row["shift"] = test["shift"]
        row["verdict"] = test["verdict"]
    for e in energies:
        files = _figure(m, controllers, e, sizes, out / f"controllers_{e}")
        doc.append(Block("fig", f"Thesis allocation vs response threshold at energy {e}: a box per "
                                f"controller at each swarm size, 10 runs each (run metrics one value "
                                f"per run, robot metrics pooled over robots x seeds; whiskers 1.5 "
                                f"IQR, outliers not drawn).", files))
    doc.append(Block("table", df=pl.DataFrame(rows)))
    doc.append(Block("list", items=[f"energy {t['energy']}, N={t['robots']}: {describe_test(t)}"
                                    for t in tests if t["verdict"] in ("higher", "lower")]))
    return doc
