"""Every thesis metric of one recording, from the recording alone (through recorder's reader).

Definitions (README, "Metrics"; the thesis's section 4.3):
- distance: sum over ticks of the displacement between consecutive recorded poses;
- time per task: ticks in each state x dt, grouped by the task the recording says each state
  counts as (its vocabulary's `tasks`; TASKS below are the ones always reported);
- zone time: ticks in the near half (y < side/2, the sink side) and in the far half;
- throughput: units deposited at the sink by role (gatherer / relayer), from deposit events;
- recharges: dock visits that recharged (recharge events).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np
import polars as pl

from swarmlog.metrics.funnel import FUNNEL_ROBOT, FUNNEL_RUN, Funnel
from swarmlog.recorder.reader import Recording, event_rows

# the tasks a robot's time is reported in (thesis section 4.3's, and the energy robots' of its
# future work); which states count as which, the recording says (its vocabulary's `tasks`)
TASKS = ("gatherer", "relayer", "exchange", "idle", "recharge", "deposition", "terminate", "dead",
         "energy")
ROLES = ("gatherer", "relayer")

# the thesis's future work (docs/future-work.md): what each extension changes
FUTURE_RUN = ("units_per_handoff", "units_per_deposit_gatherer", "units_per_deposit_relayer",
              "units_recovered", "recovery_time_s", "notice_time_s", "energy_robots",
              "energy_delivered", "energy_transfers", "dock_visits_energy_robots",
              "dock_visits_others", "recharge_time_others_s", "refill_time_energy_robots_s")
FUTURE_ROBOT = ("energy_given", "energy_received")


# metrics compared per robot (pooled over robots x seeds) and per run (over seeds)
ROBOT_METRICS = ("distance", *(f"time_{t}_s" for t in TASKS), *(f"frac_{t}" for t in TASKS),
                 "near_s", "far_s", "frac_near", "frac_far", "deposits_gatherer", "deposits_relayer", "deposits_total",
                 "recharges", "min_battery", *FUNNEL_ROBOT, *FUTURE_ROBOT)
RUN_METRICS = ("completion_time_s", "duration_s", "units_sensed", "units_deposited",
               "deposits_gatherer", "deposits_relayer", "units_lost", "dead_robots", "stuck_events",
               "stuck_per_robot_hour",
               "recharges", "min_battery", "coverage", "messages_sent", "messages_delivered",
               "messages_dropped", *FUNNEL_RUN, *FUTURE_RUN)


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


def _message_counts(pairs: Counter) -> pl.DataFrame:
    """Messages by type and status, sorted by both."""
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


class _Run:
    """What the metrics need of a run, accumulated batch by batch (recorder Batch): per robot
    distance, state ticks, near-half ticks, minimum battery; the events and message counts
    the metrics use. Nothing else of a batch is kept, so a run of any length fits."""

    EVENT_KINDS = ("deposit", "recharge", "cell_visited", "data_transferred", "run_end",
                   "data_lost", "loss_noticed", "energy_transferred")
    COUNTED = ("blob_sensed", "data_lost", "robot_dead", "stuck")

    def __init__(self, rec: Recording):
        n, ns = rec.n_robots, len(rec.state_names)
        self.n, self.half = n, rec.world["side"] / 2.0
        self.ticks = 0
        self.counts = np.zeros((n, ns), np.int64)
        self.dist = np.zeros(n)
        self.near = np.zeros(n, np.int64)
        self.min_battery = np.full(n, np.inf)
        self.last: tuple[np.ndarray, np.ndarray] | None = None
        self.events: dict[str, list] = {k: [] for k in self.EVENT_KINDS}
        self.kinds: Counter = Counter()
        self.pairs: Counter = Counter()
        self.funnel = Funnel(n)

    def add(self, b) -> None:
        a = b.arrays
        if len(b.ticks):
            x, y = a["x"], a["y"]
            if self.last is not None:  # the step from the previous batch's last tick
                x, y = np.vstack([self.last[0], x]), np.vstack([self.last[1], y])
            self.dist += distance(x, y)
            self.last = (a["x"][-1:], a["y"][-1:])
            self.counts += state_ticks(a["state"], self.counts.shape[1])
            self.near += (a["y"] < self.half).sum(axis=0)
            np.minimum(self.min_battery, a["battery"].min(axis=0), out=self.min_battery)
            self.ticks += len(b.ticks)
        ev = b.events
        for kind in self.EVENT_KINDS:
            self.events[kind] += event_rows(ev, kind)
        self.kinds.update(k for k in ev["kind"].to_list() if k in self.COUNTED)
        msgs = b.messages
        self.pairs.update(zip(msgs["type"].to_list(), msgs["status"].to_list(), strict=True))
        self.funnel.add(msgs)


def _deposits(acc: _Run) -> tuple[np.ndarray, list[tuple[int, str, int]], np.ndarray]:
    """Units deposited per robot and role (n, 2), the deposits in tick order (tick, role,
    units), and recharges per robot."""
    dep = np.zeros((acc.n, 2), np.int64)
    rows = []
    for t, r, d in acc.events["deposit"]:
        dep[r, ROLES.index(d["role"])] += int(d["units"])
        rows.append((t, d["role"], int(d["units"])))
    rech = np.zeros(acc.n, np.int64)
    for _, r, _ in acc.events["recharge"]:
        rech[r] += 1
    return dep, rows, rech


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def _future(acc: _Run, dt: float) -> dict:
    """Units per hand-off and per deposit trip by role (buffers); units lost and then
    recovered, with the median time from the loss to the swarm noticing it and to the unit's
    deposit (data-loss handling). Every unit is one cell's reading: a cell names it."""
    per_trip = {role: [int(d["units"]) for _, _, d in acc.events["deposit"] if d["role"] == role]
                for role in ROLES}
    lost = {int(d["cell"]): t for t, _, d in acc.events["data_lost"]}
    noticed = {int(d["cell"]): t for t, _, d in acc.events["loss_noticed"]}
    deposited = {int(c): t for t, _, d in acc.events["deposit"]
                 for c in str(d["cells"]).split(",") if c != ""}
    back = [deposited[c] - t for c, t in lost.items() if c in deposited and deposited[c] > t]
    seen = [noticed[c] - t for c, t in lost.items() if c in noticed]
    return {
        "units_per_handoff": _mean([int(d["units"]) for _, _, d in acc.events["data_transferred"]]),
        "units_per_deposit_gatherer": _mean(per_trip["gatherer"]),
        "units_per_deposit_relayer": _mean(per_trip["relayer"]),
        "units_recovered": len(back),
        "recovery_time_s": float(np.median(back)) * dt if back else None,
        "notice_time_s": float(np.median(seen)) * dt if seen else None,
    }


def _energy_roles(robots: pl.DataFrame, transfers: int) -> dict:
    """Task C by role: energy robots against the others (dock visits; time recharging or
    waiting for energy; an energy robot's time driving to the dock to refill)."""
    er = robots.filter(pl.col("energy_robot"))
    others = robots.filter(~pl.col("energy_robot"))
    return {
        "energy_robots": er.height,
        "energy_delivered": float(robots["energy_given"].sum()),
        "energy_transfers": transfers,
        "dock_visits_energy_robots": int(er["recharges"].sum()),
        "dock_visits_others": int(others["recharges"].sum()),
        "recharge_time_others_s": float(others["time_recharge_s"].mean()) if others.height else None,
        "refill_time_energy_robots_s": float(er["time_refill_s"].mean()) if er.height else None,
    }


def _per_robot(rec: Recording, acc: _Run, dep: np.ndarray, rech: np.ndarray) -> pl.DataFrame:
    dt, n, ticks = rec.dt, acc.n, acc.ticks
    vocab = rec.vocabulary
    tasks = np.array(vocab["tasks"], dtype=object)
    robot = {"robot": np.arange(n, dtype=np.int32), "distance": acc.dist}
    extra = [t for t in dict.fromkeys(vocab["tasks"]) if t not in TASKS]  # a controller's own
    for task in (*TASKS, *extra):  # (a task no state counts as: 0 ticks)
        tk = acc.counts[:, tasks == task].sum(axis=1)
        robot[f"time_{task}_s"] = tk * dt
        robot[f"frac_{task}"] = tk / ticks if ticks else np.zeros(n)
    robot["near_s"] = acc.near * dt
    robot["far_s"] = (ticks - acc.near) * dt
    robot["frac_near"] = acc.near / ticks if ticks else np.zeros(n)
    robot["frac_far"] = (ticks - acc.near) / ticks if ticks else np.zeros(n)
    robot["deposits_gatherer"] = dep[:, 0]
    robot["deposits_relayer"] = dep[:, 1]
    robot["deposits_total"] = dep.sum(axis=1)
    robot["recharges"] = rech
    robot["min_battery"] = acc.min_battery.astype(np.float64) if ticks else np.full(n, np.nan)
    given, received = np.zeros(n), np.zeros(n)
    for _, r, d in acc.events["energy_transferred"]:
        given[r] += float(d["energy"])
        received[int(d["to"])] += float(d["energy"])
    robot["energy_given"], robot["energy_received"] = given, received
    robot["energy_robot"] = robot["time_energy_s"] > 0
    # an energy robot's way to the dock to refill: its task's states bound for a dock to charge
    refill = (tasks == "energy") & np.array(["recharging" in f for f in vocab["flags"]], dtype=bool)
    robot["time_refill_s"] = acc.counts[:, refill].sum(axis=1) * dt
    return pl.DataFrame(robot)


def _coverage(visited: list[tuple[int, int, dict]], n_cells: int, dt: float) -> pl.DataFrame:
    vticks, per_tick = np.unique(np.array([t for t, _, _ in visited], np.int64), return_counts=True)
    cum = np.cumsum(per_tick)
    return pl.DataFrame({"tick": pl.Series(vticks, dtype=pl.Int64), "time_s": vticks * dt,
                         "cells_visited": pl.Series(cum, dtype=pl.UInt32),
                         "coverage": cum / n_cells})


def compute(rec: Recording) -> RunMetrics:
    """Every metric of one recording, in one pass over its batches (a chunk at a time for a
    big file: memory stays bounded)."""
    acc = _Run(rec)
    for b in rec.iter_batches():
        acc.add(b)
    dt, n, ticks = rec.dt, acc.n, acc.ticks
    dep, deposit_rows, rech = _deposits(acc)
    relay_run, relay_robot = acc.funnel.result(acc.events["data_transferred"],
                                               (int(dep[:, 0].sum()), int(dep[:, 1].sum())))
    per_robot = _per_robot(rec, acc, dep, rech).with_columns(
        **{k: pl.Series(v) for k, v in relay_robot.items()})
    n_cells = rec.world["grid"] ** 2
    coverage = _coverage(acc.events["cell_visited"], n_cells, dt)
    status_total = Counter()
    for (_, st), c in acc.pairs.items():
        status_total[st] += c
    ends = acc.events["run_end"]
    outcome = ends[-1][2]["outcome"] if ends else "incomplete"
    visited = coverage["cells_visited"]
    duration_h = n * ticks * dt / 3600
    per_run = {
        "path": str(rec.path),
        "seed": rec.seed,
        "robots": n,
        "outcome": outcome,
        "complete": rec.complete,
        "ticks": ticks,
        "duration_s": ticks * dt,
        "completion_time_s": (ticks - 1) * dt if outcome == "completed" else None,
        "units_sensed": acc.kinds["blob_sensed"],
        "units_deposited": int(dep.sum()),
        "deposits_gatherer": int(dep[:, 0].sum()),
        "deposits_relayer": int(dep[:, 1].sum()),
        "units_lost": acc.kinds["data_lost"],
        "dead_robots": acc.kinds["robot_dead"],
        "stuck_events": acc.kinds["stuck"],
        "stuck_per_robot_hour": acc.kinds["stuck"] / duration_h if duration_h else None,
        "recharges": int(rech.sum()),
        "min_battery": float(acc.min_battery.min()) if ticks else None,
        "coverage": float(visited[-1] / n_cells) if len(visited) else 0.0,
        "messages_sent": status_total["sent"],
        "messages_delivered": status_total["delivered"],
        "messages_dropped": status_total["dropped"],
    }
    per_run.update(relay_run)
    per_run.update(_future(acc, dt))
    per_run.update(_energy_roles(per_robot, len(acc.events["energy_transferred"])))
    mcount = _message_counts(acc.pairs)
    for t, s, c in mcount.iter_rows():
        per_run[f"msg_{t}_{s}"] = int(c)
    return RunMetrics(per_robot, per_run, coverage, _throughput(deposit_rows, dt), mcount)
