"""Every thesis metric of one recording, from the recording alone (through recorder's reader).

Definitions (SPEC section 8):
- distance: sum over ticks of the displacement between consecutive recorded poses;
- time per task: ticks in each state x dt, grouped as the thesis's tasks (TASKS below);
- zone time: ticks in the near half (y < side/2, the sink side) and in the far half;
- throughput: units deposited at the sink by role (gatherer / relayer), from deposit events;
- recharges: dock visits that recharged (recharge events).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np
import polars as pl

from swarmlog.metrics.funnel import FUNNEL_ROBOT, FUNNEL_RUN, funnel
from swarmlog.recorder.reader import Recording, event_rows

TASKS: dict[str, tuple[str, ...]] = {
    "gatherer": ("explore", "sense"),
    "relayer": ("to_exchange", "relay"),
    "exchange": ("recruit", "exchange"),
    "idle": ("available",),
    "recharge": ("recharge",),
    "deposition": ("deposit",),
    "terminate": ("terminate",),
    "dead": ("dead",),
}
ROLES = ("gatherer", "relayer")

# metrics compared per robot (pooled over robots x seeds) and per run (over seeds)
ROBOT_METRICS = ("distance", *(f"time_{t}_s" for t in TASKS), *(f"frac_{t}" for t in TASKS),
                 "near_s", "far_s", "deposits_gatherer", "deposits_relayer", "deposits_total",
                 "recharges", "min_battery", *FUNNEL_ROBOT)
RUN_METRICS = ("completion_time_s", "duration_s", "units_sensed", "units_deposited",
               "deposits_gatherer", "deposits_relayer", "units_lost", "dead_robots", "stuck_events",
               "recharges", "min_battery", "coverage", "messages_sent", "messages_delivered",
               "messages_dropped", *FUNNEL_RUN)


@dataclass
class RunMetrics:
    per_robot: pl.DataFrame
    per_run: dict
    coverage: pl.DataFrame  # tick, time_s, cells_visited, coverage
    throughput: pl.DataFrame  # tick, time_s, role, cumulative units
    messages: pl.DataFrame  # type, status, count


def _throughput(rows: list[tuple[int, str, int]], dt: float) -> pl.DataFrame:
    """Deposits in tick order (stable) with the cumulative units of their role."""
    total: dict[str, int] = {}
    out = []
    for t, role, units in sorted(rows, key=lambda r: r[0]):
        total[role] = total.get(role, 0) + units
        out.append((t, t * dt, role, units, total[role]))
    return pl.DataFrame(out, schema={"tick": pl.Int64, "time_s": pl.Float64, "role": pl.String,
                                     "units": pl.Int64, "cumulative": pl.Int64}, orient="row")


def _message_counts(msgs: pl.DataFrame) -> pl.DataFrame:
    """Messages by type and status, sorted by both."""
    pairs = Counter(zip(msgs["type"].to_list(), msgs["status"].to_list(), strict=True))
    keys = sorted(pairs)
    return pl.DataFrame({"type": pl.Series([k[0] for k in keys], dtype=pl.String),
                         "status": pl.Series([k[1] for k in keys], dtype=pl.String),
                         "count": pl.Series([pairs[k] for k in keys], dtype=pl.UInt32)})


def state_ticks(state: np.ndarray, n_states: int) -> np.ndarray:
    """(robots, states) tick counts from the (ticks, robots) state array."""
    t, n = state.shape
    flat = state.astype(np.int64) + np.arange(n, dtype=np.int64)[None, :] * n_states
    return np.bincount(flat.ravel(), minlength=n * n_states).reshape(n, n_states)


def distance(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Per-robot path length: sum of per-tick displacements (float32 poses, float64 sums)."""
    if len(x) < 2:
        return np.zeros(x.shape[1])
    x64, y64 = x.astype(np.float64), y.astype(np.float64)
    return np.hypot(np.diff(x64, axis=0), np.diff(y64, axis=0)).sum(axis=0)


def _deposits(ev: pl.DataFrame, n: int) -> tuple[np.ndarray, list[tuple[int, str, int]], np.ndarray]:
    """Units deposited per robot and role (n, 2), the deposits in tick order (tick, role,
    units), and recharges per robot, from the events."""
    dep = np.zeros((n, 2), np.int64)
    rows = []
    for t, r, d in event_rows(ev, "deposit"):
        dep[r, ROLES.index(d["role"])] += int(d["units"])
        rows.append((t, d["role"], int(d["units"])))
    rech = np.zeros(n, np.int64)
    for _, r, _ in event_rows(ev, "recharge"):
        rech[r] += 1
    return dep, rows, rech


def _per_robot(rec: Recording, a: dict, dep: np.ndarray, rech: np.ndarray) -> pl.DataFrame:
    dt, n, names = rec.dt, rec.n_robots, rec.state_names
    ticks = len(a["tick"])
    counts = state_ticks(a["state"], len(names)) if ticks else np.zeros((n, len(names)), np.int64)
    col = {s: i for i, s in enumerate(names)}
    near = (a["y"] < rec.world["side"] / 2.0).sum(axis=0) if ticks else np.zeros(n, np.int64)
    robot = {"robot": np.arange(n, dtype=np.int32), "distance": distance(a["x"], a["y"])}
    for task, states in TASKS.items():
        tk = sum(counts[:, col[s]] for s in states)
        robot[f"time_{task}_s"] = tk * dt
        robot[f"frac_{task}"] = tk / ticks if ticks else np.zeros(n)
    robot["near_s"] = near * dt
    robot["far_s"] = (ticks - near) * dt
    robot["deposits_gatherer"] = dep[:, 0]
    robot["deposits_relayer"] = dep[:, 1]
    robot["deposits_total"] = dep.sum(axis=1)
    robot["recharges"] = rech
    robot["min_battery"] = a["battery"].min(axis=0).astype(np.float64) if ticks else np.full(n, np.nan)
    return pl.DataFrame(robot)


def _coverage(ev: pl.DataFrame, n_cells: int, dt: float) -> pl.DataFrame:
    vticks, per_tick = np.unique(ev["tick"].filter(ev["kind"] == "cell_visited").to_numpy(),
                                 return_counts=True)
    cum = np.cumsum(per_tick)
    return pl.DataFrame({"tick": pl.Series(vticks, dtype=pl.Int64), "time_s": vticks * dt,
                         "cells_visited": pl.Series(cum, dtype=pl.UInt32),
                         "coverage": cum / n_cells})


def compute(rec: Recording) -> RunMetrics:
    a = rec.robot_arrays()
    dt, n = rec.dt, rec.n_robots
    ticks = len(a["tick"])
    ev = rec.events()
    dep, deposit_rows, rech = _deposits(ev, n)
    msgs = rec.messages()
    relay_run, relay_robot = funnel(msgs, ev, n, (int(dep[:, 0].sum()), int(dep[:, 1].sum())))
    per_robot = _per_robot(rec, a, dep, rech).with_columns(
        **{k: pl.Series(v) for k, v in relay_robot.items()})
    n_cells = rec.world["grid"] ** 2
    coverage = _coverage(ev, n_cells, dt)
    mcount = _message_counts(msgs)
    status = msgs["status"]
    status_total = {s: int((status == s).sum()) for s in ("sent", "delivered", "dropped")}
    kinds = ev["kind"]
    outcome = rec.outcome
    visited = coverage["cells_visited"]
    per_run = {
        "path": str(rec.path),
        "seed": rec.seed,
        "robots": n,
        "outcome": outcome,
        "complete": rec.complete,
        "ticks": ticks,
        "duration_s": ticks * dt,
        "completion_time_s": (ticks - 1) * dt if outcome == "completed" else None,
        "units_sensed": int((kinds == "blob_sensed").sum()),
        "units_deposited": int(dep.sum()),
        "deposits_gatherer": int(dep[:, 0].sum()),
        "deposits_relayer": int(dep[:, 1].sum()),
        "units_lost": int((kinds == "data_lost").sum()),
        "dead_robots": int((kinds == "robot_dead").sum()),
        "stuck_events": int((kinds == "stuck").sum()),
        "recharges": int(rech.sum()),
        "min_battery": float(a["battery"].min()) if ticks else None,
        "coverage": float(visited[-1] / n_cells) if len(visited) else 0.0,
        "messages_sent": status_total["sent"],
        "messages_delivered": status_total["delivered"],
        "messages_dropped": status_total["dropped"],
    }
    per_run.update(relay_run)
    for t, s, c in mcount.iter_rows():
        per_run[f"msg_{t}_{s}"] = int(c)
    return RunMetrics(per_robot, per_run, coverage, _throughput(deposit_rows, dt), mcount)
