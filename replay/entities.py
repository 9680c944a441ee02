"""What a replay shows, as Rerun entities, built column-wise (`send_columns`) from the recording.

Entity paths (one code path for replay and, later, live streaming):
  /world/walls, /world/grid, /world/sinks, /world/docks, /world/exchange_points   static
  /world/cells/visited   boxes of the visited cells, growing over time
  /world/blobs           data blobs in their colours, gone once sensed
  /world/robots/{i}      disc of the robot's radius, coloured by FSM state, labelled id + role
  /world/robots/{i}/heading, /world/robots/{i}/trail
  /world/messages/{type} arrows sender -> receiver at the delivery tick
  /plots/battery/{i}, /plots/buffer/{i}, /plots/deposits/{role}
  /states/{i}            state timeline (StateChange)
  /events                text log
Timelines: `tick` (sequence) and `sim_time` (duration, seconds).
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from swarmlog.recorder.reader import Recording
from swarmlog.replay.style import (
    BLOB_COLOURS,
    FALLBACK,
    MESSAGE_COLOURS,
    ROLE_OF_STATE,
    pack_rgba,
    state_palette,
)

TRAIL_SECONDS = 30.0


@dataclass(frozen=True)
class ReplayOptions:
    start: float | None = None  # seconds
    end: float | None = None
    robots: tuple[int, ...] | None = None
    every: int = 1
    trails: bool = True
    messages: bool = True


def _times(ticks: np.ndarray, dt: float) -> list:
    return [rr.TimeColumn("tick", sequence=ticks),
            rr.TimeColumn("sim_time", duration=ticks.astype(np.float64) * dt)]


def blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(origin="/world", name="arena"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/plots/battery", name="battery"),
                rrb.TimeSeriesView(origin="/plots/buffer", name="buffer"),
                rrb.TimeSeriesView(origin="/plots/deposits", name="deposits by role"),
                rrb.StateTimelineView(origin="/states", name="FSM state"),
                rrb.TextLogView(origin="/events", name="events"),
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="sim_time"),
        collapse_panels=False,
    )


def send_static(stream: rr.RecordingStream, world: dict) -> None:
    s, g, c = world["side"], world["grid"], world["cell"]
    corners = np.array([[0, 0], [s, 0], [s, s], [0, s], [0, 0]], dtype=np.float32)
    stream.log("/world/walls", rr.LineStrips2D([corners], colors=[(30, 30, 30)], radii=0.03),
               static=True)
    lines = [[[k * c, 0], [k * c, g * c]] for k in range(g + 1)]
    lines += [[[0, k * c], [g * c, k * c]] for k in range(g + 1)]
    stream.log("/world/grid", rr.LineStrips2D(lines, colors=[(220, 220, 220)], radii=0.005),
               static=True)
    for name, key, colour in (("sinks", "sinks", (95, 39, 205)), ("docks", "docks", (254, 202, 87)),
                              ("exchange_points", "exchange_points", (238, 82, 83))):
        pts = np.array(world[key], dtype=np.float32)
        stream.log(f"/world/{name}", rr.Points2D(pts, radii=0.5 if name != "exchange_points" else 0.3,
                                                 colors=[(*colour, 90)],
                                                 labels=[f"{name[:-1]} {k}" for k in range(len(pts))]),
                   static=True)


def _changes(rows: list[tuple[int, np.ndarray]], tick_lo: int, tick_hi: int):
    return [(t, v) for t, v in rows if tick_lo <= t <= tick_hi]


def send_world_changes(stream, rec: Recording, ticks: np.ndarray, opts: ReplayOptions) -> None:
    """Visited cells and remaining blobs, re-sent at the ticks where they change."""
    world, dt = rec.world, rec.dt
    lo, hi = int(ticks[0]), int(ticks[-1])
    ev = rec.events()
    g, c = world["grid"], world["cell"]
    visits = ev.filter(ev["kind"] == "cell_visited")
    cells_by_tick: dict[int, list[int]] = {}
    for t, d in zip(visits["tick"].to_list(), visits["data"].to_list(), strict=True):
        cells_by_tick.setdefault(t, []).append(json.loads(d)["cell"])
    visited: list[int] = []
    snap_t, centres = [], []
    for t in sorted(cells_by_tick):
        visited += cells_by_tick[t]
        if lo <= t <= hi:
            ids = np.array(visited)
            snap_t.append(t)
            centres.append(np.stack([(ids % g + 0.5) * c, (ids // g + 0.5) * c], 1))
    if snap_t:
        lengths = [len(x) for x in centres]
        allc = np.concatenate(centres).astype(np.float32)
        stream.send_columns("/world/cells/visited", indexes=_times(np.array(snap_t), dt),
                            columns=rr.Boxes2D.columns(
                                centers=allc, half_sizes=np.full_like(allc, c / 2 * 0.96),
                                colors=np.full(len(allc), 0xB4DCF03C, np.uint32)).partition(lengths))
    blobs = world["blobs"]
    bcell = {b["cell"]: k for k, b in enumerate(blobs)}
    bxy = np.array([[b["x"], b["y"]] for b in blobs], dtype=np.float32).reshape(-1, 2)
    bcol = np.array([(*BLOB_COLOURS.get(b["colour"], FALLBACK), 255) for b in blobs], np.uint8).reshape(-1, 4)
    sensed = ev.filter(ev["kind"] == "blob_sensed")
    gone_at = {}
    for t, d in zip(sensed["tick"].to_list(), sensed["data"].to_list(), strict=True):
        gone_at.setdefault(t, []).append(bcell[json.loads(d)["cell"]])
    alive = np.ones(len(blobs), bool)
    snap_t, idx = [], []
    for t in sorted(gone_at):
        if t < lo:
            alive[gone_at[t]] = False
    snap_t.append(lo)
    idx.append(np.flatnonzero(alive))
    for t in sorted(gone_at):
        if lo <= t <= hi:
            alive[gone_at[t]] = False
            snap_t.append(t)
            idx.append(np.flatnonzero(alive))
    sel = np.concatenate(idx) if idx else np.zeros(0, int)
    stream.send_columns("/world/blobs", indexes=_times(np.array(snap_t), dt),
                        columns=rr.Points2D.columns(positions=bxy[sel], radii=np.full(len(sel), 0.12, np.float32),
                                                    colors=pack_rgba(bcol[sel])).partition([len(i) for i in idx]))


def send_robots(stream, ticks: np.ndarray, a: dict, names: list[str], robots: np.ndarray,
                radius: float, dt: float, trails: bool, start_row: int = 0) -> None:
    """Per-tick robot columns: pose, heading, colour by state, labels, battery, buffer, state."""
    palette = pack_rgba(state_palette(names))
    times = _times(ticks, dt)
    for i in robots.tolist():
        xy = np.stack([a["x"][:, i], a["y"][:, i]], 1)
        st = a["state"][:, i]
        th = a["theta"][:, i]
        path = f"/world/robots/{i}"
        stream.send_columns(path, indexes=times, columns=rr.Points2D.columns(
            positions=xy, colors=palette[st], radii=np.full(len(st), radius, np.float32)))
        ch = np.flatnonzero(np.diff(st.astype(np.int16), prepend=-1))
        labels = [f"{i} {ROLE_OF_STATE.get(names[s], names[s])}" for s in st[ch].tolist()]
        stream.send_columns(path, indexes=_times(ticks[ch], dt),
                            columns=rr.Points2D.columns(labels=labels))
        stream.send_columns(f"/states/{i}", indexes=_times(ticks[ch], dt),
                            columns=rr.StateChange.columns(state=[names[s] for s in st[ch].tolist()]))
        vec = np.stack([np.cos(th), np.sin(th)], 1) * (radius * 1.8)
        stream.send_columns(f"{path}/heading", indexes=times, columns=rr.Arrows2D.columns(
            origins=xy, vectors=vec.astype(np.float32), colors=palette[st]))
        stream.send_columns(f"/plots/battery/{i}", indexes=times,
                            columns=rr.Scalars.columns(scalars=a["battery"][:, i].astype(np.float64)))
        stream.send_columns(f"/plots/buffer/{i}", indexes=times,
                            columns=rr.Scalars.columns(scalars=a["buffer"][:, i].astype(np.float64)))
        if trails and len(ticks) > 1:
            step = max(1, int(round(1.0 / dt / max(1, (ticks[1] - ticks[0])))))
            span = max(2, int(TRAIL_SECONDS / dt / max(1, ticks[1] - ticks[0])))
            rows = np.arange(0, len(ticks), step)
            strips = [xy[max(0, r - span): r + 1: max(1, step // 2)] for r in rows]
            stream.send_columns(f"{path}/trail", indexes=_times(ticks[rows], dt),
                                columns=rr.LineStrips2D.columns(
                                    strips=strips, radii=np.full(len(rows), 0.01, np.float32),
                                    colors=np.full(len(rows), 0x7F7F7F80, np.uint32)))


def send_messages(stream, rec: Recording, a: dict, row_of_tick: dict, lo: int, hi: int,
                  robots: set[int] | None) -> None:
    msgs = rec.messages()
    d = msgs.filter((msgs["status"] == "delivered") & (msgs["tick"] >= lo) & (msgs["tick"] <= hi))
    if robots is not None:
        d = d.filter(d["sender"].is_in(list(robots)) | d["receiver"].is_in(list(robots)))
    x_all, y_all = a["x_full"], a["y_full"]
    for mtype in sorted(set(d["type"].to_list())):
        sub = d.filter(d["type"] == mtype).sort("tick")
        t = sub["tick"].to_numpy()
        s, r = sub["sender"].to_numpy(), sub["receiver"].to_numpy()
        rows = np.array([row_of_tick[v] for v in t.tolist()])
        o = np.stack([x_all[rows, s], y_all[rows, s]], 1)
        v = np.stack([x_all[rows, r], y_all[rows, r]], 1) - o
        uniq, counts = np.unique(t, return_counts=True)
        colour = (*MESSAGE_COLOURS.get(mtype, FALLBACK), 200)
        stream.send_columns(f"/world/messages/{mtype}", indexes=_times(uniq, rec.dt),
                            columns=rr.Arrows2D.columns(
                                origins=o.astype(np.float32), vectors=v.astype(np.float32),
                                colors=np.full(len(t), pack_rgba(np.array([colour], np.uint8))[0], np.uint32),
                                radii=np.full(len(t), 0.015, np.float32)).partition(counts))


def send_events(stream, rec: Recording, lo: int, hi: int) -> None:
    ev = rec.events()
    ev = ev.filter((ev["tick"] >= lo) & (ev["tick"] <= hi)).sort("tick")
    if not ev.height:
        return
    texts = [f"{k} robot {r} {d}" if r >= 0 else f"{k} {d}"
             for k, r, d in zip(ev["kind"].to_list(), ev["robot"].to_list(), ev["data"].to_list(),
                                strict=True)]
    levels = ["WARN" if k in ("robot_dead", "data_lost", "stuck", "handoff_failed") else "INFO"
              for k in ev["kind"].to_list()]
    t = ev["tick"].to_numpy()
    uniq, counts = np.unique(t, return_counts=True)
    stream.send_columns("/events", indexes=_times(uniq, rec.dt),
                        columns=rr.TextLog.columns(text=texts, level=levels).partition(counts))
    dep = ev.filter(ev["kind"] == "deposit")
    for role in ("gatherer", "relayer"):
        rows = [(tk, json.loads(d)["units"]) for tk, d in zip(dep["tick"].to_list(), dep["data"].to_list(), strict=True)
                if json.loads(d)["role"] == role]
        if not rows:
            continue
        tk = np.array([r[0] for r in rows])
        cum = np.cumsum([r[1] for r in rows]).astype(np.float64)
        stream.send_columns(f"/plots/deposits/{role}", indexes=_times(tk, rec.dt),
                            columns=rr.Scalars.columns(scalars=cum))


def send_recording(stream: rr.RecordingStream, rec: Recording, opts: ReplayOptions) -> dict:
    """Everything of one recording into `stream`. Returns what was sent (for messages)."""
    a_full = rec.robot_arrays()
    all_ticks = a_full["tick"]
    if not len(all_ticks):
        raise ValueError("the recording holds no ticks")
    dt = rec.dt
    lo = 0 if opts.start is None else int(round(opts.start / dt))
    hi = int(all_ticks[-1]) if opts.end is None else int(round(opts.end / dt))
    rows = np.flatnonzero((all_ticks >= lo) & (all_ticks <= hi))
    if not len(rows):
        raise ValueError(f"no ticks between {opts.start} s and {opts.end} s")
    rows = rows[:: max(1, opts.every)]
    a = {k: a_full[k][rows] for k in ("x", "y", "theta", "battery", "buffer", "state")}
    ticks = all_ticks[rows]
    n = rec.n_robots
    robots = np.arange(n) if opts.robots is None else np.array(sorted(set(opts.robots)))
    if len(robots) and (robots.min() < 0 or robots.max() >= n):
        raise ValueError(f"--robots: ids go from 0 to {n - 1}")
    send_static(stream, rec.world)
    send_world_changes(stream, rec, ticks, opts)
    send_robots(stream, ticks, a, rec.state_names, robots, float(rec.world["robot_radius"]), dt,
                opts.trails)
    if opts.messages:
        row_of_tick = {int(t): k for k, t in enumerate(all_ticks.tolist())}
        full = {"x_full": a_full["x"], "y_full": a_full["y"]}
        send_messages(stream, rec, full, row_of_tick, int(ticks[0]), int(ticks[-1]),
                      None if opts.robots is None else set(robots.tolist()))
    send_events(stream, rec, int(ticks[0]), int(ticks[-1]))
    return {"ticks": len(ticks), "robots": len(robots)}
