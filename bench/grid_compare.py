"""Two sweeps of the thesis grid side by side, from their recordings alone: what a change moved.

Usage: python bench/grid_compare.py runs/before runs/after [--markdown out.md]

Prints, for each folder: outcomes (completed / timeout / other, dead robots, units lost, stuck
events), the relay funnel pooled over all runs, per energy level the completion time, distance
and recharges per robot (medians and IQR) and the relayer share, and per slice of the thesis's
figure set (thesis tables 4.2-4.17) the funnel and relayer share at each level. Robot metrics are
medians over robots x seeds; run metrics (shares, rates) medians over runs.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import polars as pl

from swarmlog.levels import GRID_PARAMS as PARAMS
from swarmlog.metrics.api import measure
from swarmlog.metrics.compare import level_key
from swarmlog.metrics.report import FIGURES, NAMES

FUNNEL = ("applicants_per_request", "accepts_delivered", "handoffs_per_request",
          "first_choice_success", "fallback_success", "relayer_share")


def _med(v) -> str:
    v = np.asarray([x for x in v if x is not None], float)
    v = v[np.isfinite(v)]
    if not len(v):
        return "-"
    q1, m, q3 = np.percentile(v, [25, 50, 75])
    return f"{m:.3g} [{q1:.3g}-{q3:.3g}]"


def _pooled(runs: pl.DataFrame) -> dict:
    s = {k: runs[k].sum() for k in ("requests_sent", "handoffs", "fallbacks_tried",
                                    "fallbacks_succeeded", "selections")}
    return {"runs": runs.height, **s,
            "handoffs per request": s["handoffs"] / max(s["requests_sent"], 1),
            "fallback success": s["fallbacks_succeeded"] / max(s["fallbacks_tried"], 1),
            "relayer share": runs["deposits_relayer"].sum() / max(runs["units_deposited"].sum(), 1)}


def summary(folder: Path, jobs: int) -> list[str]:
    m = measure([folder], jobs=jobs)
    r, rob = m.runs, m.robots
    out = [f"## {folder} ({r.height} runs)", ""]
    oc = r["outcome"].value_counts().sort("outcome")
    out.append("outcomes: " + ", ".join(f"{o} {c}" for o, c in oc.iter_rows())
               + f"; dead robots {r['dead_robots'].sum()}, units lost {r['units_lost'].sum()}, "
               f"stuck events {r['stuck_events'].sum()}")
    out.append("pooled funnel: " + ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}"
                                             for k, v in _pooled(r).items()))
    out += ["", "| energy | completion s | distance m/robot | recharges/robot | relayer share |",
            "|---|---|---|---|---|"]
    for e in sorted(set(r["cfg:energy.level"].to_list()), key=level_key):
        rr, ro = r.filter(pl.col("cfg:energy.level") == e), rob.filter(pl.col("cfg:energy.level") == e)
        out.append(f"| {e} | {_med(rr['completion_time_s'].to_list())} | {_med(ro['distance'].to_list())} "
                   f"| {_med(ro['recharges'].to_list())} | {_med(rr['relayer_share'].to_list())} |")
    out += ["", "| slice (held) | level | runs | " + " | ".join(FUNNEL) + " |",
            "|---|---|---|" + "---|" * len(FUNNEL)]
    for group, (_cols, figs, table) in FIGURES.items():
        for varied, held in table.items():
            sub = r
            for k, v in held.items():
                sub = sub.filter(pl.col(f"cfg:{PARAMS[k]}") == v)
            label = f"{group} {figs} vs {NAMES[varied]} ({', '.join(f'{k}={v}' for k, v in held.items())})"
            key = f"cfg:{PARAMS[varied]}"
            for lvl in sorted(set(sub[key].to_list()), key=level_key):
                s = sub.filter(pl.col(key) == lvl)
                out.append(f"| {label} | {lvl} | {s.height} | "
                           + " | ".join(_med(s[c].to_list()) for c in FUNNEL) + " |")
                label = ""
    return out + [""]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folders", nargs="+", type=Path)
    ap.add_argument("-j", "--jobs", type=int, default=2)
    ap.add_argument("--markdown", type=Path)
    args = ap.parse_args()
    lines = []
    for f in args.folders:
        lines += summary(f, args.jobs)
    text = "\n".join(lines)
    print(text)
    if args.markdown:
        args.markdown.write_text(text + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
