"""The relay funnel as a figure: what share of the requests got how far, one bar group per
compared group of runs (pooled over the group's runs, so every request counts once)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl

# stage label, count column (summed over runs): requests that got at least so far
STAGES = (
    ("reached (share of the other robots)", "n_reached"),
    ("answered by an applicant", "n_answered"),
    ("a relayer selected", "selections"),
    ("an accept delivered", "n_accept_delivered"),
    ("confirmed by the relayer", "n_confirmed"),
    ("handed off", "handoffs"),
)


def funnel_table(runs: pl.DataFrame, group: pl.Series) -> pl.DataFrame:
    """Per group: runs, requests, and each stage as a share of the requests (reached: of the
    other robots); the first accept's fate counts once per request."""
    df = runs.with_columns(group.alias("group"))
    rows = []
    for g in df["group"].unique(maintain_order=True).to_list():
        sub = df.filter(pl.col("group") == g)
        req = max(int(sub["requests_sent"].sum()), 1)
        others = max(int((sub["requests_sent"] * (sub["robots"] - 1)).sum()), 1)
        row = {"group": g, "runs": sub.height, "requests": int(sub["requests_sent"].sum()),
               STAGES[0][0]: float(sub[STAGES[0][1]].sum()) / others}
        for label, col in STAGES[1:]:
            row[label] = float(sub[col].sum()) / req
        row["relayer share of deposits"] = float(sub["deposits_relayer"].sum()) / max(
            int(sub["units_deposited"].sum()), 1)
        rows.append(row)
    return pl.DataFrame(rows)


def funnel_figure(table: pl.DataFrame, out: Path, title: str, caption: str = "") -> list[Path]:
    """Grouped horizontal bars: one row per stage, one bar per group. PNG and SVG."""
    from swarmlog.metrics.figures import plt_agg, save_figure
    plt = plt_agg()
    labels = [s for s, _ in STAGES] + ["relayer share of deposits"]
    groups = table["group"].to_list()
    k = len(groups)
    fig, ax = plt.subplots(figsize=(11, 0.45 * len(labels) * max(k, 2) ** 0.5 + 1.6))
    height = 0.8 / max(k, 1)
    cmap = plt.get_cmap("viridis", max(k, 2))
    y = np.arange(len(labels))
    for j, g in enumerate(groups):
        vals = [float(table[label][j]) for label in labels]
        ax.barh(y - 0.4 + height * (j + 0.5), vals, height=height, color=cmap(j),
                label=f"{g} ({int(table['requests'][j])} requests)")
    ax.set_yticks(y, labels)
    ax.invert_yaxis()
    ax.set_xlim(0, 1)
    ax.set_xlabel("share of the relay requests (first row: of the other robots; last: of the units)")
    ax.set_title(title)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    return save_figure(fig, out, caption)
