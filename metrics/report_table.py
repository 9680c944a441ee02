"""Terminal tables for metrics (rich), fitted to the terminal's width.

A run is named by its file and the config values that vary among the runs shown (its seed
apart), so rows can be told apart. Columns are added in order of importance while they fit;
the rest are named in a last line (`--output` writes every column).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import polars as pl
from rich import box
from rich.console import Console
from rich.table import Table

from swarmlog.metrics.labels import key_name, metric_name
from swarmlog.metrics.stats import SHIFT_CONVENTION, TOO_FEW

# (column, header), most important first
RUN_COLUMNS = (("outcome", "outcome"), ("completion_time_s", "completion s"),
               ("units_deposited", "deposited"), ("deposits_relayer", "by relayers"),
               ("dead_robots", "dead"), ("units_lost", "lost"), ("recharges", "recharges"),
               ("stuck_events", "stuck"), ("min_battery", "min battery"),
               ("handoffs", "hand-offs"), ("messages_sent", "messages"), ("robots", "robots"))
ROBOT_COLUMNS = (("robot", "robot"), ("distance", "distance m"),
                 ("time_gatherer_s", "gathering s"), ("time_relayer_s", "relaying s"),
                 ("time_exchange_s", "exchange s"), ("time_idle_s", "idle s"),
                 ("time_recharge_s", "recharge s"), ("time_deposition_s", "deposit s"),
                 ("deposits_gatherer", "dep. gatherer"), ("deposits_relayer", "dep. relayer"),
                 ("recharges", "recharges"), ("time_terminate_s", "parked s"))
PAD = 3  # a column's cell padding and rule
MAX_VARIED = 3  # varied config keys shown before the metrics


def console() -> Console:
    """The terminal's console: its width (COLUMNS when set; 80 when not a terminal)."""
    return Console()


def fmt(v) -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}" if abs(v) < 1e5 else f"{v:,.0f}"
    return str(v)


def run_names(paths: list[str]) -> list[str]:
    """Each file by its name, or by its path below the folders all of them share when two
    files have the same name."""
    names = [Path(p).name for p in paths]
    if len(set(names)) == len(names):
        return names
    common = os.path.commonpath([str(Path(p).parent) for p in paths]) if paths else ""
    return [os.path.relpath(p, common) if common else p for p in paths]


def varied(df: pl.DataFrame) -> list[str]:
    """The config columns whose values differ among these rows, the seed aside."""
    return [c for c in df.columns if c.startswith("cfg:") and c not in ("cfg:run.seed", "cfg:seed")
            and df[c].n_unique() > 1]


def _number(cell: str) -> bool:
    try:
        float(cell.replace(",", ""))
    except ValueError:
        return cell in ("-", "")
    return True


def _fit(columns: list[tuple[str, list[str]]], width: int) -> int:
    """How many of the columns (header, cells), in order, fit in `width`."""
    used, k = 1, 0
    for header, cells in columns:
        w = max([len(header), *(len(c) for c in cells)]) + PAD
        if used + w > width and k > 0:
            break
        used += w
        k += 1
    return k


def _print(title: str, columns: list[tuple[str, list[str]]], con: Console, note: str = "") -> None:
    k = _fit(columns, con.width)
    t = Table(title=title, box=box.SIMPLE_HEAD, title_justify="left", pad_edge=False)
    for header, cells in columns[:k]:
        numeric = all(_number(c) for c in cells)
        t.add_column(header, justify="right" if numeric else "left", no_wrap=True)
    rows = len(columns[0][1]) if columns else 0
    for r in range(rows):
        t.add_row(*[cells[r] for _, cells in columns[:k]])
    con.print(t)
    left = [h for h, _ in columns[k:]]
    if left:
        con.print(f"not shown at this width: {', '.join(left)} (--output FILE writes every column)",
                  highlight=False)
    if note:
        con.print(note, highlight=False)


def print_table(df: pl.DataFrame, per: str, m=None, con: Console | None = None) -> None:
    """The runs (or robots) table: file, varied config values, seed, then the metrics."""
    con = con or console()
    cols: list[tuple[str, list[str]]] = [("run", run_names(df["path"].to_list()))]
    values = [(key_name(c[4:]), [fmt(v) for v in df[c].to_list()]) for c in varied(df)]
    cols += values[:MAX_VARIED]
    if df["seed"].n_unique() > 1:
        cols.append(("seed", [fmt(v) for v in df["seed"].to_list()]))
    for c, header in (RUN_COLUMNS if per == "run" else ROBOT_COLUMNS):
        if c in df.columns:
            cols.append((header, [fmt(v) for v in df[c].to_list()]))
    cols += values[MAX_VARIED:]  # more varied keys than fit first: after the metrics
    note = ""
    if "complete" in df.columns and not df["complete"].all():
        note = "some recordings are incomplete: measured on their readable part"
    _print(f"metrics per {per} ({df.height} rows)", cols, con, note)


def _shift_text(tr: dict) -> str:
    if not np.isfinite(tr["shift"]):
        return "no shift (a group has no values)"
    if tr["verdict"] == TOO_FEW:
        return f"shift {tr['shift']:+.3g} ({TOO_FEW})"
    return f"shift {tr['shift']:+.3g} [{tr['ci_low']:+.3g}, {tr['ci_high']:+.3g}]: {tr['verdict']}"


def print_compare(summary: pl.DataFrame, tests: pl.DataFrame, keys: list[str],
                  con: Console | None = None) -> None:
    """Per metric: a heading with its unit, a line per group (n, median, IQR, mean), and the
    test over runs (p Holm-corrected) with the shift of the last group over the first and the
    verdict in words. Metrics that are 0 in every group are named in one line at the end."""
    con = con or console()
    tmap = {(r["scope"], r["metric"]): r for r in tests.iter_rows(named=True)}
    width = max([len(g) for g in summary["group"].to_list()] or [5])
    zero = []
    for (scope, metric), rows in summary.group_by(["scope", "metric"], maintain_order=True):
        if rows["q1"].abs().max() == 0 and rows["q3"].abs().max() == 0 and rows["mean"].abs().max() == 0:
            zero.append(metric_name(metric, scope))
            continue
        con.print(f"[bold]{metric_name(metric, scope)}[/]")
        for r in rows.iter_rows(named=True):
            con.print(f"  {r['group']:<{width}}  n {r['n']:>5}  median {fmt(r['median']):>8}  "
                      f"IQR {fmt(r['iqr']):>7}  mean {fmt(r['mean']):>8}", highlight=False)
        tr = tmap[(scope, metric)]
        p = "-" if tr["p_holm"] is None else fmt(tr["p_holm"])
        con.print(f"  {tr['test']} over {tr['runs']} runs: p (Holm) {p}; {_shift_text(tr)}",
                  highlight=False)
    if zero:
        con.print(f"0 in every group: {', '.join(zero)}", highlight=False)
    what = ", ".join(key_name(k) for k in keys)
    con.print(f"Groups by {what}, in level order. Medians over robots x seeds (robot metrics) or "
              "runs; tests over runs (a robot metric: each run's median over its robots), p "
              f"Holm-corrected over every metric; {SHIFT_CONVENTION}; verdict: higher or lower "
              "in the last group (\"not significant after Holm\" when the corrected p is 0.05 "
              "or more), or no difference found.", highlight=False)
