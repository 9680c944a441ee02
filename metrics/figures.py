"""The thesis's figures (4.4-4.19), from measured recordings: one figure per thesis figure,
captioned with its number and the parameters held, the quantities compared side by side,
human labels with units, one colour per task and per role (swarmlog/palette.py) in every
figure. Boxes pool robots x seeds, as the thesis's do (the caption says so); the statistics
are over runs (metrics/stats.py)."""

from __future__ import annotations

import pickle
from concurrent.futures import Executor
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import polars as pl

from swarmlog.metrics.labels import axis_name, value_name
from swarmlog.palette import ROLE_COLOURS, TASK_COLOURS, TASK_LABELS, mpl

# (column, task) of the time-per-task figure: the thesis's six tasks, as shares of the run, and
# its zone time in a panel of its own (terminate, parked once every cell is visited, is not one
# of the thesis's tasks)
TASK_COLUMNS = (("frac_gatherer", "gatherer"), ("frac_relayer", "relayer"),
                ("frac_exchange", "exchange"), ("frac_idle", "idle"),
                ("frac_recharge", "recharge"), ("frac_deposition", "deposition"))
ZONE_COLUMNS = (("frac_near", "near half"), ("frac_far", "far half"))
DPI = 300


def plt_agg():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    plt.rcParams.update({"font.size": 10, "axes.spines.top": False, "axes.spines.right": False,
                         "svg.hashsalt": "swarmlog", "svg.fonttype": "none"})
    return plt


_RENDERING: list[tuple] = []  # (executor, futures) of the open `rendering` blocks, innermost last


@contextmanager
def rendering(executor: Executor | None):
    """Inside, `save_figure` hands each figure, pickled, to `executor`'s processes to lay out
    and write, and returns its paths at once: the drawing of one figure overlaps the writing
    of the others (a figure's layout and its SVG and PNG are most of a report's figure time).
    On leaving, every figure is written; the first that failed raises its error there. The
    files are byte for byte those `save_figure` writes itself (a figure pickles whole). With
    no executor, figures are written where they are drawn (inside an outer block too)."""
    pending: list = []
    _RENDERING.append((executor, pending))
    try:
        yield
    except BaseException:
        for f in pending:
            f.cancel()
        raise
    finally:
        _RENDERING.pop()
    for f in pending:
        f.result()


def save_figure(fig, path: Path) -> list[Path]:
    """`path` as SVG (text as text; no date: same data, same bytes) and as a 300 dpi PNG. The
    caption belongs to the document that shows the figure, not to the image. Inside
    `rendering`, the files are written by its processes and exist once it ends."""
    path.parent.mkdir(parents=True, exist_ok=True)
    out = [path.with_name(f"{path.name}.{ext}") for ext in ("svg", "png")]  # names may hold dots
    executor, pending = _RENDERING[-1] if _RENDERING else (None, [])
    if executor is None:
        _write(fig, out)
    else:
        pending.append(executor.submit(_write, pickle.dumps(fig), out))
        plt_agg().close(fig)
    return out


def _write(fig, paths: list[Path]) -> None:
    """Lay out `fig` (or the pickled bytes of one) and write it to its SVG and PNG paths."""
    plt = plt_agg()  # first: the backend and the save-time settings, in a worker too
    if isinstance(fig, bytes):
        fig = pickle.loads(fig)  # noqa: S301 - our own figure, from this process's parent
    fig.tight_layout()
    for p in paths:
        fig.savefig(p, dpi=DPI, metadata={"Date": None} if p.suffix == ".svg" else None)
    plt.close(fig)


def _label(key: str, level: str) -> str:
    return value_name(key, level)


def _by_level(df: pl.DataFrame, key: str, levels: list[str], col: str) -> list[np.ndarray]:
    return [df.filter(pl.col(f"cfg:{key}") == v)[col].drop_nulls().cast(pl.Float64).to_numpy()
            for v in levels]


def boxes(ax, data, positions, colour, width=0.6):
    b = ax.boxplot(data, positions=positions, widths=width, patch_artist=True, showfliers=False,
                   medianprops={"color": "black"})
    for patch in b["boxes"]:
        patch.set_facecolor(mpl(colour, 0.75))
    return b


def distance(robots: pl.DataFrame, key: str, levels: list[str], path: Path):
    plt = plt_agg()
    fig, ax = plt.subplots(figsize=(6, 4))
    boxes(ax, _by_level(robots, key, levels, "distance"), range(len(levels)), (120, 120, 120))
    ax.set_xticks(range(len(levels)), [_label(key, v) for v in levels])
    ax.set_xlabel(axis_name(key))
    ax.set_ylabel("distance travelled per robot (m)")
    return save_figure(fig, path)


def time_per_task(robots: pl.DataFrame, key: str, levels: list[str], path: Path):
    """The thesis's six task times side by side at every level, as shares of the run; the zone
    time (near and far half) in a second panel."""
    plt = plt_agg()
    fig, (ax, az) = plt.subplots(1, 2, figsize=(max(7, 2.4 * len(levels) + 1.5) + 2.6, 4.4),
                                 gridspec_kw={"width_ratios": [3, 1]})
    for axis, cols in ((ax, TASK_COLUMNS), (az, ZONE_COLUMNS)):
        k = len(cols)
        for j, (col, task) in enumerate(cols):
            pos = [i * (k + 1.5) + j for i in range(len(levels))]
            boxes(axis, _by_level(robots, key, levels, col), pos, TASK_COLOURS[task], width=0.8)
            axis.bar([0], [0], color=mpl(TASK_COLOURS[task], 0.75), label=TASK_LABELS[task])
        axis.set_xticks([i * (k + 1.5) + (k - 1) / 2 for i in range(len(levels))],
                        [_label(key, v) for v in levels], fontsize=8 if axis is az else 10)
        axis.set_xlabel(axis_name(key))
        axis.set_ylim(0, 1)
    ax.set_ylabel("share of the run's time")
    ax.set_title("time per task", fontsize=9)
    az.set_title("zone time", fontsize=9)
    ax.legend(fontsize=7.5, ncol=3, loc="upper center", bbox_to_anchor=(0.5, 1.22), frameon=False)
    az.legend(fontsize=7.5, ncol=1, loc="upper center", bbox_to_anchor=(0.5, 1.22), frameon=False)
    return save_figure(fig, path)


def throughput(robots: pl.DataFrame, runs: pl.DataFrame, series: pl.DataFrame | None, key: str,
               levels: list[str], path: Path):
    """The net data deposited at the sink against time, by role: median and interquartile band
    over the runs of each level (one panel each); and the totals by role side by side."""
    plt = plt_agg()
    fig, axes = plt.subplots(1, len(levels) + 1, figsize=(3.2 * (len(levels) + 1), 3.6),
                             gridspec_kw={"width_ratios": [1.3] * len(levels) + [1]})
    end = float(runs["duration_s"].max()) if runs.height else 1.0
    grid = np.linspace(0, end, 200)
    for ax, level in zip(axes[:-1], levels, strict=True):
        paths = runs.filter(pl.col(f"cfg:{key}") == level)["path"].to_list()
        for role, colour in ROLE_COLOURS.items():
            curves = []
            for p in paths:
                s = series.filter((pl.col("path") == p) & (pl.col("role") == role)) if series is not None else None
                if s is None or not s.height:
                    curves.append(np.zeros_like(grid))
                    continue
                idx = np.searchsorted(s["time_s"].to_numpy(), grid, side="right") - 1
                vals = s["cumulative"].to_numpy()
                curves.append(np.where(idx >= 0, vals[np.clip(idx, 0, None)], 0))
            if curves:
                q1, med, q3 = np.percentile(np.array(curves, float), [25, 50, 75], axis=0)
                ax.plot(grid, med, color=mpl(colour), label=f"by {role}s")
                ax.fill_between(grid, q1, q3, color=mpl(colour, 0.25), linewidth=0)
        ax.set_title(f"{axis_name(key)} {_label(key, level)}", fontsize=9)
        ax.set_xlabel("simulated time (s)")
    axes[0].set_ylabel("data deposited at the sink (units)")
    axes[0].legend(fontsize=8, frameon=False)
    ax = axes[-1]
    for j, (role, colour) in enumerate(ROLE_COLOURS.items()):
        pos = [i * 3 + j for i in range(len(levels))]
        boxes(ax, _by_level(runs, key, levels, f"deposits_{role}"), pos, colour, width=0.8)
    long = max((len(_label(key, v)) for v in levels), default=0) > 8
    ax.set_xticks([i * 3 + 0.5 for i in range(len(levels))], [_label(key, v) for v in levels],
                  fontsize=8, rotation=30 if long else 0, ha="right" if long else "center")
    ax.set_title("total per run, by role", fontsize=9)
    ax.set_ylabel("units deposited per run")
    return save_figure(fig, path)


def recharges(robots: pl.DataFrame, key: str, levels: list[str], path: Path):
    """Dock visits per robot: a box per level, every robot as a dot (whole numbers, so the dots
    of a level are spread sideways, never moved off their value), the mean, and the share of
    robots that never recharged."""
    plt = plt_agg()
    data = _by_level(robots, key, levels, "recharges")
    fig, ax = plt.subplots(figsize=(6, 4))
    boxes(ax, data, range(len(levels)), TASK_COLOURS["recharge"])
    rng = np.random.default_rng(0)
    for i, d in enumerate(data):
        ax.scatter(i + rng.uniform(-0.25, 0.25, len(d)), d, s=4, color=mpl((90, 90, 90), 0.35),
                   linewidths=0)
        if len(d):
            ax.plot([i - 0.3, i + 0.3], [d.mean()] * 2, color=mpl((200, 30, 30)), linewidth=1)
    ax.plot([], [], color=mpl((200, 30, 30)), label="mean")
    ax.legend(fontsize=8, frameon=False, loc="upper right")
    top = max((float(d.max()) for d in data if len(d)), default=1.0)
    for i, d in enumerate(data):
        if len(d):
            ax.text(i, top * 1.08 + 0.2, f"{100 * np.mean(d == 0):.0f}% never", ha="center", fontsize=8)
    ax.set_ylim(-0.3, top * 1.2 + 0.6)
    ax.set_xticks(range(len(levels)), [_label(key, v) for v in levels])
    ax.set_xlabel(axis_name(key))
    ax.set_ylabel("recharges per robot (dock visits)")
    return save_figure(fig, path)
