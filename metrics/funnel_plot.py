"""The relay funnel as a figure and a table: what share of the relay requests got how far, one
bar per group of runs (pooled over the group's runs, so every request counts once), with the
spread of the same share over the group's runs; and the share of the units relayers deposited."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl

# stage label, count column (summed over runs): requests that got at least so far. Every stage
# is a share of the requests sent.
STAGES = (
    ("heard by another robot", "n_heard"),
    ("answered by an applicant", "n_answered"),
    ("a relayer selected", "selections"),
    ("an accept delivered", "n_accept_delivered"),
    ("confirmed by the relayer", "n_confirmed"),
    ("handed off", "handoffs"),
)
SHARE = "relayer share of deposits"


def _runs_of(runs: pl.DataFrame, group: str) -> pl.DataFrame:
    return runs.filter(pl.col("group") == group)


def funnel_table(runs: pl.DataFrame, order: list[str]) -> pl.DataFrame:
    """Per group (a `group` column of `runs`, in `order`): runs, requests, each stage as a share
    of the requests, and the relayer share of the units deposited, all pooled over the runs."""
    rows = []
    for g in order:
        sub = _runs_of(runs, g)
        req = int(sub["requests_sent"].sum())
        row = {"group": g, "runs": sub.height, "requests": req}
        for label, col in STAGES:
            row[label] = float(sub[col].sum()) / req if req else None
        units = int(sub["units_deposited"].sum())
        row[SHARE] = float(sub["deposits_relayer"].sum()) / units if units else None
        rows.append(row)
    return pl.DataFrame(rows)


def _run_shares(sub: pl.DataFrame, col: str, of: str) -> np.ndarray:
    """One share per run (runs with nothing to divide by left out)."""
    den = sub[of].cast(pl.Float64).to_numpy()
    num = sub[col].cast(pl.Float64).fill_null(0).to_numpy()
    keep = den > 0
    return num[keep] / den[keep]


def funnel_figure(runs: pl.DataFrame, order: list[str], out: Path) -> list[Path]:
    """Grouped horizontal bars: a row per stage and a bar per group, each the pooled share with
    the interquartile range of the per-run shares as a whisker; the relayer share of the units
    in a panel of its own. PNG and SVG."""
    from swarmlog.metrics.figures import plt_agg, save_figure
    plt = plt_agg()
    table = funnel_table(runs, order)
    k = len(order)
    fig, (ax, axs) = plt.subplots(2, 1, figsize=(10, 0.42 * (len(STAGES) + 1) * max(k, 2) ** 0.5 + 2.2),
                                  gridspec_kw={"height_ratios": [len(STAGES), 1.3]})
    height = 0.8 / max(k, 1)
    cmap = plt.get_cmap("viridis", max(k, 2))
    for axis, rows in ((ax, [(lb, c, "requests_sent") for lb, c in STAGES]),
                       (axs, [(SHARE, "deposits_relayer", "units_deposited")])):
        y = np.arange(len(rows))
        for j, g in enumerate(order):
            sub = _runs_of(runs, g)
            vals = [table[label][j] for label, _, _ in rows]
            vals = [np.nan if v is None else float(v) for v in vals]
            spread = [_run_shares(sub, col, of) for _, col, of in rows]
            lo = [v - np.percentile(s, 25) if len(s) else 0.0 for v, s in zip(vals, spread, strict=True)]
            hi = [np.percentile(s, 75) - v if len(s) else 0.0 for v, s in zip(vals, spread, strict=True)]
            ax_y = y - 0.4 + height * (j + 0.5)
            axis.barh(ax_y, vals, height=height, color=cmap(j),
                      xerr=[np.clip(lo, 0, None), np.clip(hi, 0, None)],
                      error_kw={"elinewidth": 0.8, "capsize": 2, "ecolor": (0.2, 0.2, 0.2)},
                      label=f"{g} ({int(table['requests'][j])} requests, {int(table['runs'][j])} runs)")
        axis.set_yticks(y, [label for label, _, _ in rows])
        axis.invert_yaxis()
        axis.set_xlim(0, 1)
    ax.set_xlabel("share of the relay requests sent")
    axs.set_xlabel("share of the units deposited at the sink")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    return save_figure(fig, out)
