"""The figures of docs/reproduction.md, from the mechanism tables (metrics/mechanisms.py) of one
or more sets of runs (before and after a rule change, say), side by side."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl

from swarmlog.metrics.compare import level_key
from swarmlog.metrics.figures import boxes, plt_agg, save_figure

COLOURS = ((46, 134, 222), (238, 82, 83), (16, 172, 132), (150, 150, 150), (255, 159, 67))


def _c(i: int):
    return tuple(x / 255 for x in COLOURS[i % len(COLOURS)])


def _levels(df: pl.DataFrame, key: str) -> list[str]:
    return sorted(set(df[key].to_list()), key=level_key)


def _grouped_boxes(ax, sets: dict, table: str, col: str, key: str, filt=None, scale=1.0):
    names = list(sets)
    lv = _levels(next(iter(sets.values()))[table], key)
    k = len(names)
    for j, name in enumerate(names):
        df = sets[name][table]
        if filt is not None:
            df = df.filter(filt)
        data = [df.filter(pl.col(key) == v)[col].drop_nulls().cast(pl.Float64).to_numpy() * scale
                for v in lv]
        boxes(ax, data, [i * (k + 1) + j for i in range(len(lv))], COLOURS[j % len(COLOURS)], width=0.8)
        ax.bar([0], [0], color=_c(j), label=name)
    ax.set_xticks([i * (k + 1) + (k - 1) / 2 for i in range(len(lv))], [f"{key}={v}" for v in lv])


def origin(sets: dict, out: Path) -> list[Path]:
    """Where relayed data comes from: units by their cell's distance from the sink, by role."""
    plt = plt_agg()
    fig, axes = plt.subplots(1, len(sets), figsize=(4.6 * len(sets), 3.4), squeeze=False, sharey=True)
    bins = np.arange(0, 16.5, 1.0)
    for ax, (name, t) in zip(axes[0], sets.items(), strict=True):
        u = t["unit"]
        for role, c in (("gatherer", (0.3, 0.55, 0.85)), ("relayer", (0.9, 0.4, 0.3))):
            d = u.filter(pl.col("role") == role)["sink_distance"].to_numpy()
            ax.hist(d, bins=bins, alpha=0.65, color=c, label=f"{role} ({len(d) / max(1, u.height):.0%})")
        far = u["far"].mean() if u.height else np.nan
        ax.axvline(7.5, color="k", lw=0.8, ls="--")
        ax.set_title(f"{name}: {far:.0%} of units sensed far", fontsize=9)
        ax.set_xlabel("distance of the unit's cell from the sink (m)")
        ax.legend(fontsize=8, frameon=False)
    axes[0, 0].set_ylabel("units deposited (all runs)")
    return save_figure(fig, out / "origin")


def requests(sets: dict, out: Path) -> list[Path]:
    """When requests happen and what becomes of them; how many gatherers wait at once."""
    plt = plt_agg()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6), squeeze=False)
    ax0, ax1, ax2 = axes[0]
    bins = np.linspace(0, 1, 11)
    for j, (name, t) in enumerate(sets.items()):
        r = t["request"]
        tot, _ = np.histogram(r["run_share"].to_numpy(), bins)
        ok, _ = np.histogram(r.filter(pl.col("served"))["run_share"].to_numpy(), bins)
        mid = (bins[:-1] + bins[1:]) / 2
        ax0.plot(mid, tot / max(1, r["path"].n_unique()), color=_c(j), label=f"{name}: requests")
        ax0.plot(mid, ok / np.maximum(tot, 1), color=_c(j), ls="--", label=f"{name}: share served")
        w = t["wait"]
        vals = np.arange(0, max(2, int(w["most_waiting"].max() or 1)) + 1)
        frac = [(w["most_waiting"] == v).mean() for v in vals]
        ax1.bar(vals + 0.4 * j - 0.2, frac, width=0.4, color=_c(j), label=name)
    ax0.set_xlabel("time in the run (share of its length)")
    ax0.set_ylabel("requests per run / share served")
    ax0.legend(fontsize=7, frameon=False)
    ax1.set_xlabel("most gatherers waiting for a relayer at once, during a wait")
    ax1.set_ylabel("share of waits")
    ax1.legend(fontsize=8, frameon=False)
    _grouped_boxes(ax2, sets, "wait", "wait_s", "T")
    ax2.set_ylabel("a gatherer's wait, request to hand-off or giving up (s)")
    ax2.legend(fontsize=8, frameon=False)
    return save_figure(fig, out / "requests")


def served_by(sets: dict, out: Path, key: str) -> list[Path]:
    """Applicants per request and the share of requests served against one parameter."""
    plt = plt_agg()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.4), squeeze=False)
    _grouped_boxes(axes[0, 0], sets, "request", "applicants", key)
    axes[0, 0].set_ylabel("applicants per request")
    lv = _levels(next(iter(sets.values()))["request"], key)
    k = len(sets)
    for j, (name, t) in enumerate(sets.items()):
        per = (t["request"].group_by("path", key).agg(pl.col("served").mean()))
        data = [per.filter(pl.col(key) == v)["served"].to_numpy() for v in lv]
        boxes(axes[0, 1], data, [i * (k + 1) + j for i in range(len(lv))], COLOURS[j % len(COLOURS)], width=0.8)
        axes[0, 1].bar([0], [0], color=_c(j), label=name)
    axes[0, 1].set_xticks([i * (k + 1) + (k - 1) / 2 for i in range(len(lv))], [f"{key}={v}" for v in lv])
    axes[0, 1].set_ylabel("share of a run's requests served")
    axes[0, 1].legend(fontsize=8, frameon=False)
    return save_figure(fig, out / f"served_by_{key}")


def sources(sets: dict, out: Path) -> list[Path]:
    """From which state the applicants come, and why they became available."""
    plt = plt_agg()
    fig, axes = plt.subplots(1, len(sets), figsize=(4.8 * len(sets), 3.4), squeeze=False, sharey=True)
    for ax, (name, t) in zip(axes[0], sets.items(), strict=True):
        a = t["application"].with_columns(
            pl.when(pl.col("cause") == "relay_request_heard").then(pl.lit("a request heard"))
            .otherwise(pl.lit("nothing else to do")).alias("why"))
        g = a.group_by("came_from", "why").len().sort("len", descending=True)
        states = g.group_by("came_from").agg(pl.col("len").sum()).sort("len", descending=True)["came_from"].to_list()
        bottom = np.zeros(len(states))
        for j, why in enumerate(("a request heard", "nothing else to do")):
            v = np.array([g.filter((pl.col("came_from") == s) & (pl.col("why") == why))["len"].sum() for s in states], float)
            v /= max(1, a.height)
            ax.bar(states, v, bottom=bottom, color=_c(j), label=why)
            bottom += v
        ax.set_title(f"{name}: {a.height} applications", fontsize=9)
        ax.tick_params(axis="x", rotation=30)
        ax.legend(fontsize=8, frameon=False)
    axes[0, 0].set_ylabel("share of applications,\nby the task just completed")
    return save_figure(fig, out / "sources")


def strategy(sets: dict, out: Path) -> list[Path]:
    """How different the two strategies' picks are: applicants per request, how often max
    energy and nearest pick the same robot, the chosen against the passed over."""
    plt = plt_agg()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6), squeeze=False)
    ax0, ax1, ax2 = axes[0]
    for j, (name, t) in enumerate(sets.items()):
        r = t["request"]
        vals = np.arange(0, 7)
        frac = [(r["applicants"].clip(upper_bound=6) == v).mean() for v in vals]
        ax0.bar(vals + 0.4 * j - 0.2, frac, width=0.4, color=_c(j), label=name)
        c = t["choice"]
        n = r.height
        same = (c["same_pick"].sum() + (r["applicants"] <= 1).sum()) / max(1, n)
        ax1.bar([j], [same], width=0.5, color=_c(j))
        ax1.text(j, same, f"{same:.0%}", ha="center", va="bottom", fontsize=9)
        for s, marker in (("0", "o"), ("1", "^")):
            cc = c.filter(pl.col("S") == s)
            cc = cc.sample(min(cc.height, 1500), seed=0) if cc.height else cc  # a readable cloud
            ax2.scatter(cc["passed_dist"] - cc["chosen_dist"], cc["chosen_energy"] - cc["passed_energy"],
                        s=4, alpha=0.35, color=_c(j), marker=marker, rasterized=True,
                        label=f"{name}, strategy {s}")
    ax0.set_xlabel("applicants at the slot's end (6 = 6 or more)")
    ax0.set_ylabel("share of requests")
    ax0.legend(fontsize=8, frameon=False)
    ax1.set_ylabel("share of requests where both\nstrategies pick the same robot")
    ax1.set_xticks(range(len(sets)), [n.replace(" (", "\n(") for n in sets], fontsize=8)
    ax1.set_xlim(-0.75, len(sets) - 0.25)
    ax1.set_ylim(0, 1)
    ax2.axhline(0, color="k", lw=0.5)
    ax2.axvline(0, color="k", lw=0.5)
    ax2.set_xlabel("distance saved by the chosen (m)")
    ax2.set_ylabel("energy the chosen has over\nthe passed over (units)")
    ax2.legend(fontsize=7, frameon=False, markerscale=3)
    return save_figure(fig, out / "strategy")


def energy(sets: dict, out: Path) -> list[Path]:
    """Each robot's energy budget: spent per task and left at the end, against its capacity,
    at each energy level (the recharge slice: T=2tmin, N=14, S=0) and over all runs."""
    plt = plt_agg()
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), squeeze=False)
    _grouped_boxes(axes[0, 0], sets, "budget", "spent", "E")
    lv = _levels(next(iter(sets.values()))["budget"], "E")
    caps = []
    for i, v in enumerate(lv):
        cap = next(iter(sets.values()))["budget"].filter(pl.col("E") == v)["capacity"].median()
        caps.append(cap)
        k = len(sets)
        axes[0, 0].hlines(cap, i * (k + 1) - 0.5, i * (k + 1) + k - 0.5, color="k", ls="--", lw=0.8)
    axes[0, 0].set_ylabel("energy spent per robot and run (units)")
    handles, _ = axes[0, 0].get_legend_handles_labels()
    cap_line = plt.Line2D([], [], color="k", ls="--", lw=0.8)
    axes[0, 0].legend(handles + [cap_line], list(sets) + ["battery capacity"], fontsize=8,
                      frameon=False, ncol=3, loc="upper left")
    axes[0, 0].set_ylim(0, max(caps + [axes[0, 0].get_ylim()[1]]) * 1.2)
    tasks = ("gatherer", "relayer", "exchange", "idle", "recharge", "deposition", "terminate")
    name, t = list(sets.items())[-1]
    b = t["budget"]
    bottom = np.zeros(len(lv))
    for j, task in enumerate(tasks):
        v = np.array([b.filter(pl.col("E") == e)[f"spent_{task}"].median() for e in lv])
        axes[0, 1].bar(lv, v, bottom=bottom, label=task, color=plt.cm.tab10(j))
        bottom += v
    axes[0, 1].set_ylabel("median spent per robot and task (units)")
    axes[0, 1].set_title(name, fontsize=9)
    axes[0, 1].set_ylim(0, bottom.max() * 1.35)
    axes[0, 1].legend(fontsize=7, frameon=False, ncol=4, loc="upper center")
    return save_figure(fig, out / "energy")


def draw_all(sets: dict, out: Path) -> list[Path]:
    files = []
    for f in (origin, requests, sources, strategy, energy):
        files += f(sets, out)
    for key in ("T", "E", "N", "S"):
        files += served_by(sets, out, key)
    return files
