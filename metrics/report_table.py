"""Terminal tables for metrics (rich)."""

from __future__ import annotations

import polars as pl
from rich.console import Console
from rich.table import Table

RUN_COLUMNS = ("path", "seed", "robots", "outcome", "completion_time_s", "units_sensed",
               "deposits_gatherer", "deposits_relayer", "units_lost", "dead_robots",
               "recharges", "stuck_events", "min_battery", "messages_sent")
ROBOT_COLUMNS = ("path", "robot", "distance", "time_gatherer_s", "time_relayer_s",
                 "time_exchange_s", "time_idle_s", "time_recharge_s", "time_deposition_s",
                 "time_terminate_s", "deposits_gatherer", "deposits_relayer", "recharges")


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.2f}"
    return str(v)


def print_table(df: pl.DataFrame, per: str, console: Console | None = None) -> None:
    console = console or Console(width=200)
    cols = [c for c in (RUN_COLUMNS if per == "run" else ROBOT_COLUMNS) if c in df.columns]
    t = Table(title=f"metrics per {per}", show_lines=False)
    for c in cols:
        t.add_column(c.replace("_", " "), justify="left" if c in ("path", "outcome") else "right")
    for row in df.select(cols).iter_rows():
        t.add_row(*[_fmt(v) for v in row])
    console.print(t)
    if "complete" in df.columns and not df["complete"].all():
        console.print("[yellow]some recordings are incomplete: measured on their readable part[/]")


def print_compare(summary: pl.DataFrame, tests: pl.DataFrame, console: Console | None = None) -> None:
    console = console or Console(width=200)
    t = Table(title="comparison: medians over robots x seeds (robot metrics) or seeds (run metrics); "
              "tests over runs (a robot metric: the run's median), p Holm-corrected")
    for c in ("scope", "metric", "group", "n", "median", "IQR", "mean", "test", "p (Holm)",
              "shift [95% CI]", "verdict"):
        t.add_column(c, justify="right" if c in ("n", "median", "IQR", "mean", "p (Holm)") else "left")
    tmap = {(r["scope"], r["metric"]): r for r in tests.iter_rows(named=True)}
    last = None
    for r in summary.iter_rows(named=True):
        key = (r["scope"], r["metric"])
        tr = tmap[key]
        first = key != last
        p = tr["p_holm"]
        shift = f"{tr['shift']:.3g} [{tr['ci_low']:.3g}, {tr['ci_high']:.3g}]"
        t.add_row(r["scope"] if first else "", r["metric"] if first else "", r["group"], str(r["n"]),
                  _fmt(r["median"]), _fmt(r["iqr"]), _fmt(r["mean"]),
                  tr["test"] if first else "", (f"{p:.3g}" if p is not None else "-") if first else "",
                  shift if first else "", f"{tr['verdict']}; {tr['direction']}" if first else "",
                  end_section=False)
        last = key
    console.print(t)
