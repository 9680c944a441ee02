"""The mechanisms behind the thesis's findings, from the recordings alone (docs/reproduction.md).

For a folder of thesis-controller runs, five tables, one row per:

- unit: a deposited data unit, the distance of its cell from the nearest sink and who
  deposited it (gatherer / relayer): where relayed data comes from;
- request: a `relay_request`, when in the run it was sent (share of the run), its applicants,
  how many other gatherers were recruiting or waiting for a relayer at that moment, and whether
  it ended in a hand-off;
- wait: a gatherer's wait for a relayer, from its request to the hand-off or to giving up,
  and the most gatherers waiting at once during it;
- application: an `available_response`, the state the applicant came from (the task it had just
  completed) and why it became available (a request heard, or nothing left to do);
- choice: a request with two or more applicants at its slot's end: whom max energy (strategy 0)
  and nearest (strategy 1) pick from the same applicants, and the energy and distance of the
  one chosen against those passed over;
- budget: a robot's energy spent per task, its recharges and the battery it ends with.

Run `python -m swarmlog.metrics.mechanisms RUNS... -o DIR` for the tables (parquet) and the
figures (metrics/mechanisms_plot.py).
"""

from __future__ import annotations

import json
import math
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import polars as pl

from swarmlog.levels import GRID_PARAMS
from swarmlog.metrics.api import expand_paths
from swarmlog.recorder.reader import event_rows, open_recording

KEYS = {k: tuple(v.split(".")) for k, v in GRID_PARAMS.items()}  # the grid's four, as config paths
TABLES = ("unit", "request", "wait", "application", "choice", "budget")
WAITING = ("recruit", "exchange")  # a gatherer waiting for its relayer


def _cells_distance(rec, cells: list[int]) -> list[float]:
    cfg = rec.config
    side, cell = float(cfg["arena"]["side"]), float(cfg["arena"]["cell"])
    cols = int(round(side / cell))
    sinks = [tuple(s) for s in cfg["world"]["sinks"]]
    out = []
    for c in cells:
        x, y = (c % cols + 0.5) * cell, (c // cols + 0.5) * cell
        out.append(min(math.dist((x, y), s) for s in sinks))
    return out


def _payload(s: str) -> dict:
    return json.loads(s) if s else {}


def units(rec, ev: pl.DataFrame) -> pl.DataFrame:
    cells, roles, ticks = [], [], []
    for tick, _, d in event_rows(ev, "deposit"):
        for c in str(d.get("cells", "")).split(","):
            if c.strip():
                cells.append(int(c))
                roles.append(d.get("role", ""))
                ticks.append(tick)
    far = float(rec.config["task"].get("far_threshold") or rec.config["arena"]["side"] / 2)
    dist = _cells_distance(rec, cells)
    return pl.DataFrame({"tick": ticks, "cell": cells, "role": roles, "sink_distance": dist,
                         "far": [d >= far for d in dist]},
                        schema={"tick": pl.Int64, "cell": pl.Int64, "role": pl.String,
                                "sink_distance": pl.Float64, "far": pl.Boolean})


def _waiting_counts(rec, arrays: dict) -> np.ndarray:
    names = rec.state_names
    codes = [names.index(s) for s in WAITING if s in names]
    return np.isin(arrays["state"], codes).sum(axis=1)


def requests_and_waits(rec, msgs: pl.DataFrame, ev: pl.DataFrame, arrays: dict):
    """(requests, waits): every request, and every gatherer's wait from request to hand-off
    (or to carrying the data itself: its next deposit)."""
    sent = msgs.filter(pl.col("status") == "sent")
    req = sent.filter(pl.col("type") == "relay_request")
    apps = sent.filter(pl.col("type") == "available_response")
    app_req = apps["payload"].str.extract(r'"request":(-?\d+)').cast(pl.Int64)
    napp = pl.DataFrame({"request": app_req, "sender": apps["sender"]}).unique().group_by(
        "request").len()
    napp = dict(zip(napp["request"].to_list(), napp["len"].to_list(), strict=True))
    handoffs = ev.filter(pl.col("kind") == "data_transferred").select("tick", "robot")
    deposits = ev.filter(pl.col("kind") == "deposit").select("tick", "robot")
    waiting = _waiting_counts(rec, arrays)
    ticks = max(1, rec.ticks)
    rq, wt = [], []
    for tick, g, payload in zip(req["tick"], req["sender"], req["payload"], strict=True):
        d = _payload(payload)
        h = handoffs.filter((pl.col("robot") == g) & (pl.col("tick") >= tick))["tick"]
        dp = deposits.filter((pl.col("robot") == g) & (pl.col("tick") >= tick))["tick"]
        h0 = int(h.min()) if len(h) else None
        d0 = int(dp.min()) if len(dp) else None
        served = h0 is not None and (d0 is None or h0 < d0)
        end = h0 if served else (d0 if d0 is not None else ticks)
        lo, hi = min(tick, len(waiting) - 1), min(end, len(waiting) - 1)
        rq.append({"tick": tick, "run_share": tick / ticks, "gatherer": g,
                   "applicants": napp.get(int(d.get("request", -1)), 0),
                   "others_waiting": int(max(0, waiting[lo] - 1)), "served": served})
        wt.append({"gatherer": g, "wait_s": (end - tick) * rec.dt, "served": served,
                   "most_waiting": int(waiting[lo:hi + 1].max()) if hi >= lo else 0})
    return (pl.DataFrame(rq, schema={"tick": pl.Int64, "run_share": pl.Float64, "gatherer": pl.Int32,
                                     "applicants": pl.Int64, "others_waiting": pl.Int64,
                                     "served": pl.Boolean}),
            pl.DataFrame(wt, schema={"gatherer": pl.Int32, "wait_s": pl.Float64, "served": pl.Boolean,
                                     "most_waiting": pl.Int64}))


def applications(fsm: pl.DataFrame, msgs: pl.DataFrame) -> pl.DataFrame:
    """Each application with what its robot did before it became available and why."""
    apps = msgs.filter((pl.col("status") == "sent") & (pl.col("type") == "available_response"))
    rows = []
    by_robot = {r: g for (r,), g in fsm.sort("tick").group_by(["robot"], maintain_order=True)}
    for tick, robot in zip(apps["tick"], apps["sender"], strict=True):
        t = by_robot.get(robot)
        before = t.filter(pl.col("tick") <= tick) if t is not None else None
        came, cause = "", ""
        if before is not None and before.height:
            enter = before.filter(pl.col("dst") == "available")
            if enter.height:
                at = enter["tick"][-1]
                cause = enter["cause"][-1]
                prior = before.filter((pl.col("tick") <= at) & (pl.col("src") != "dispatch")
                                      & (pl.col("dst") == "dispatch"))
                came = prior["src"][-1] if prior.height else "start"
        rows.append({"tick": tick, "robot": robot, "came_from": came, "cause": cause})
    return pl.DataFrame(rows, schema={"tick": pl.Int64, "robot": pl.Int32, "came_from": pl.String,
                                      "cause": pl.String})


def choices(msgs: pl.DataFrame) -> pl.DataFrame:
    """Requests with two or more applicants at the slot's end: both strategies' picks from the
    same applicants, and the chosen (first accept) against those passed over."""
    req = msgs.filter((pl.col("status") == "sent") & (pl.col("type") == "relay_request"))
    got = msgs.filter((pl.col("status") == "delivered") & (pl.col("type") == "available_response")
                      & (pl.col("receiver") == pl.col("addressee")))
    acc = msgs.filter((pl.col("status") == "sent") & (pl.col("type") == "relay_accept"))
    rid = lambda f: f["payload"].str.extract(r'"request":(-?\d+)').cast(pl.Int64)  # noqa: E731
    got = got.with_columns(request=rid(got))
    acc = acc.with_columns(request=rid(acc)).sort("tick")
    rows = []
    for payload in req["payload"]:
        d = _payload(payload)
        r, closes = int(d["request"]), int(d["closes"])
        a = got.filter((pl.col("request") == r) & (pl.col("tick") <= closes))
        apps = {}
        for s, p in zip(a["sender"], a["payload"], strict=True):
            q = _payload(p)
            apps[int(s)] = (float(q["energy"]), float(q["dist"]))
        if len(apps) < 2:
            continue
        pick0 = min(apps, key=lambda k: (-apps[k][0], k))
        pick1 = min(apps, key=lambda k: (apps[k][1], k))
        first = acc.filter(pl.col("request") == r)
        chosen = int(first["addressee"][0]) if first.height else -1
        others = [v for k, v in apps.items() if k != chosen]
        e, dd = apps.get(chosen, (np.nan, np.nan))
        rows.append({"applicants": len(apps), "same_pick": pick0 == pick1, "chosen": chosen,
                     "chosen_energy": e, "chosen_dist": dd,
                     "passed_energy": float(np.mean([o[0] for o in others])),
                     "passed_dist": float(np.mean([o[1] for o in others])),
                     "energy_gap": float(apps[pick0][0] - apps[pick1][0]),
                     "dist_gap": float(apps[pick0][1] - apps[pick1][1])})
    return pl.DataFrame(rows, schema={"applicants": pl.Int64, "same_pick": pl.Boolean,
                                      "chosen": pl.Int64, "chosen_energy": pl.Float64,
                                      "chosen_dist": pl.Float64, "passed_energy": pl.Float64,
                                      "passed_dist": pl.Float64, "energy_gap": pl.Float64,
                                      "dist_gap": pl.Float64})


def budget(rec, arrays: dict, ev: pl.DataFrame) -> pl.DataFrame:
    """Per robot: energy spent in each task (battery drops, attributed to the task of the state
    it was in), recharges, the battery at the end, the capacity."""
    b = arrays["battery"].astype(np.float64)
    st = arrays["state"]
    tasks = rec.vocabulary["tasks"]
    drop = np.clip(b[:-1] - b[1:], 0, None)  # a recharge is a rise
    task_of = np.asarray(tasks, dtype=object)[st[:-1]]
    cap = float(rec.derived.get("energy_capacity", np.nan)) if rec.derived else float(b[0].max())
    rech = ev.filter(pl.col("kind") == "recharge").group_by("robot").len()
    rech = dict(zip(rech["robot"].to_list(), rech["len"].to_list(), strict=True))
    rows = []
    for i in range(b.shape[1]):
        row = {"robot": i, "capacity": cap, "spent": float(drop[:, i].sum()),
               "end_battery": float(b[-1, i]), "recharges": int(rech.get(i, 0))}
        for t in ("gatherer", "relayer", "exchange", "idle", "recharge", "deposition", "terminate"):
            row[f"spent_{t}"] = float(drop[task_of[:, i] == t, i].sum())
        rows.append(row)
    return pl.DataFrame(rows)


def one(path: Path) -> tuple[str, dict[str, pl.DataFrame] | None]:
    try:
        rec = open_recording(path)
        arrays = rec.robot_arrays()
        ev, msgs, fsm = rec.events(), rec.messages(), rec.fsm()
        rq, wt = requests_and_waits(rec, msgs, ev, arrays)
        out = {"unit": units(rec, ev), "request": rq, "wait": wt,
               "application": applications(fsm, msgs), "choice": choices(msgs),
               "budget": budget(rec, arrays, ev)}
    except Exception as e:  # noqa: BLE001 - a study over many files skips one it cannot read
        return f"{path}: {e}", None
    cfg = rec.config
    tag = {k: str(cfg[a][b]) for k, (a, b) in KEYS.items()}
    tag |= {"seed": rec.seed, "path": str(path), **_variant(cfg)}
    return str(path), {k: v.with_columns(**{c: pl.lit(x) for c, x in tag.items()})
                       for k, v in out.items()}


def _variant(cfg: dict) -> dict:
    """The values a sensitivity experiment varies besides the thesis grid's four (a recording
    from before `task.answer` existed answered every request)."""
    return {"answer": str(cfg["task"].get("answer", "every")), "range": str(cfg["comm"]["range"]),
            "emax": str(cfg["energy"].get("emax", 4.0))}


def study(items, jobs: int = 2, progress=None) -> dict[str, pl.DataFrame]:
    paths = expand_paths(items)
    ctx = multiprocessing.get_context("spawn")
    parts: dict[str, list[pl.DataFrame]] = {k: [] for k in TABLES}
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as ex:
        for k, (_, got) in enumerate(ex.map(one, paths, chunksize=8)):
            if got is not None:
                for name, df in got.items():
                    parts[name].append(df)
            if progress:
                progress(k + 1, len(paths))
    return {k: pl.concat(v, how="diagonal_relaxed") if v else pl.DataFrame() for k, v in parts.items()}


def save(tables: dict[str, pl.DataFrame], out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for k, v in tables.items():
        v.write_parquet(out / f"{k}.parquet")


def load(out: Path) -> dict[str, pl.DataFrame]:
    return {k: pl.read_parquet(out / f"{k}.parquet") for k in TABLES}


if __name__ == "__main__":
    import argparse

    from swarmlog.cli import _progress as bar

    ap = argparse.ArgumentParser(description="The mechanism tables and figures of "
                                             "docs/reproduction.md from folders of recordings.")
    ap.add_argument("runs", nargs="+", help="folders (or files) of thesis-controller recordings")
    ap.add_argument("-o", "--output", required=True, type=Path, help="folder for tables and figures")
    ap.add_argument("--label", action="append", default=[],
                    help="a name per folder for the figures' legends (default: the folder's name)")
    ap.add_argument("-j", "--jobs", type=int, default=2)
    a = ap.parse_args()
    from swarmlog.metrics.mechanisms_plot import draw_all
    sets = {}
    for i, folder in enumerate(a.runs):
        label = a.label[i] if i < len(a.label) else Path(folder).name
        cache = a.output / "tables" / label
        if (cache / "budget.parquet").exists():
            sets[label] = load(cache)
            continue
        with bar(f"reading {label}") as tick:
            sets[label] = study([folder], jobs=a.jobs, progress=tick)
        save(sets[label], cache)
    for path in draw_all(sets, a.output):
        print(path)
