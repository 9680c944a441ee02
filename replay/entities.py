"""What a replay shows, as Rerun entities, built column-wise (`send_columns`) from the recording.

Entity paths (one code path for replay and live streaming, replay/live.py):
  /world/walls, /world/grid, /world/sinks, /world/docks, /world/exchange_points   static
  /world/cells/visited   boxes of the visited cells, growing over time
  /world/blobs           data blobs in their colours, gone once sensed
  /world/robots/{i}      disc of the robot's radius, coloured by FSM state, labelled id + role,
                         with its heading as an arrow
  /world/trails          the last 30 s of every robot's path, one strip per robot
  /world/messages/{type} arrows sender -> receiver at the delivery tick
  /plots/battery, /plots/buffer   one series per robot; /plots/deposits/{role}
  /states/{i}            state timeline (StateChange)
  /events                text log
Timelines: `tick` (sequence) and `sim_time` (duration, seconds).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import polars as pl
import rerun as rr
import rerun.blueprint as rrb
import rerun.blueprint.components as rrbc

from swarmlog.recorder.reader import Batch, Recording, event_rows
from swarmlog.replay.arena import ArenaDrawing, send_static  # noqa: F401 - send_static: live's too
from swarmlog.replay.style import (
    BLOB_COLOURS,
    FALLBACK,
    MESSAGE_COLOURS,
    pack_rgba,
    state_palette,
)
from swarmlog.replay.timing import times

TRAIL_SECONDS = 30.0


@dataclass(frozen=True)
class ReplayOptions:
    start: float | None = None  # seconds
    end: float | None = None
    robots: tuple[int, ...] | None = None
    every: int = 1
    trails: bool = True
    messages: bool = True
    follow: int | None = None  # also send /world/follow: a frame that moves with this robot


@dataclass(frozen=True)
class Playback:
    """Viewer playback settings carried by the blueprint's time panel."""

    rate: float | None = None  # playback speed (1 = real time)
    loop: bool = False
    paused: bool = False
    start: float | None = None  # seconds: the time selection starts here (Rerun 0.41 has no
    end: float | None = None    # blueprint setting for the playhead itself)


def blueprint(pb: Playback | None = None, follow: int | None = None,
              side: float | None = None) -> rrb.Blueprint:
    """The default layout; with `follow`, a second arena view centred on that robot
    (ReplayOptions.follow sends the /world/follow frame it needs); with `side` (m), the arena
    view opens framed on the whole arena."""
    pb = pb or Playback()
    # Rerun's 2D views draw +y down and ignore ViewCoordinates (rerun-io/rerun#1387), so
    # /world carries a static y-flip (send_static) and the arena is viewed from the root:
    # north is up, and a hover position reads (x, -y).
    bounds = {}
    if side is not None:
        m = 0.03 * side + 0.3
        bounds["visual_bounds"] = rrb.VisualBounds2D(x_range=[-m, side + m], y_range=[-side - m, m])
    arena = [rrb.Spatial2DView(origin="/", contents="/world/**", name="arena", **bounds)]
    if follow is not None:
        arena.append(rrb.Spatial2DView(origin="/world/follow", contents="/world/**",
                                       name=f"following robot {follow}"))
    panel: dict = {"timeline": "sim_time"}
    if pb.rate is not None:
        panel["playback_speed"] = pb.rate
    if pb.paused:
        panel["play_state"] = "paused"
    if pb.start is not None:
        end = pb.end if pb.end is not None else pb.start
        panel["time_selection"] = rrbc.AbsoluteTimeRange(int(pb.start * 1e9), int(max(end, pb.start) * 1e9))
    if pb.loop:
        panel["loop_mode"] = "selection" if pb.start is not None else "all"
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(*arena) if len(arena) > 1 else arena[0],
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/plots/battery", name="battery"),
                rrb.TimeSeriesView(origin="/plots/buffer", name="buffer"),
                rrb.TimeSeriesView(origin="/plots/deposits", name="deposits by role"),
                rrb.StateTimelineView(origin="/states", name="FSM state"),
                rrb.TextLogView(origin="/events", name="events"),
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(**panel),
        collapse_panels=False,
    )


class Drawer(ArenaDrawing):
    """Draws batches of a run into a Rerun stream, in order. Replay sends the whole run as one
    batch; live streaming sends a batch every few ticks. State carried between batches: visited
    cells, remaining blobs, deposit totals, last state per robot, trail history."""

    def __init__(self, stream: rr.RecordingStream, world: dict, vocabulary: dict, dt: float,
                 opts: ReplayOptions, n_robots: int):
        self.stream, self.world, self.dt, self.opts = stream, world, dt, opts
        self.names, self.roles = vocabulary["states"], vocabulary["roles"]
        self.n = n_robots
        robots = np.arange(n_robots) if opts.robots is None else np.array(sorted(set(opts.robots)))
        if len(robots) and (robots.min() < 0 or robots.max() >= n_robots):
            raise ValueError(f"--robots: ids go from 0 to {n_robots - 1}")
        self.robots = robots
        self.palette = pack_rgba(state_palette(vocabulary["tasks"]))
        self.radius = float(world["robot_radius"])
        g, c = world["grid"], world["cell"]
        self.grid, self.cell = g, c
        self.visited: list[int] = []
        blobs = world["blobs"]
        self.blob_index = {b["cell"]: k for k, b in enumerate(blobs)}
        self.blob_xy = np.array([[b["x"], b["y"]] for b in blobs], dtype=np.float32).reshape(-1, 2)
        self.blob_rgba = pack_rgba(np.array([(*BLOB_COLOURS.get(b["colour"], FALLBACK), 255)
                                             for b in blobs], np.uint8).reshape(-1, 4))
        self.blob_alive = np.ones(len(blobs), bool)
        self.dynamic_xps: list[tuple[float, float]] = []  # exchange points the gatherers chose
        self.blobs_sent = False
        self.deposits = {"gatherer": 0, "relayer": 0}
        self.last_state = np.full(n_robots, -1, np.int16)
        self.rows_seen = 0  # full-resolution rows drawn so far (for --every across batches)
        self.trail_tail = np.zeros((0, n_robots, 2), np.float32)
        self.ticks_sent = 0
        send_static(stream, world)
        for i in robots.tolist():  # the disc's real radius never changes
            stream.log(f"/world/robots/{i}", rr.Points2D.from_fields(radii=self.radius), static=True)
        names = [f"robot {i}" for i in robots.tolist()]
        for plot in ("battery", "buffer"):
            stream.log(f"/plots/{plot}", rr.SeriesLines(names=names), static=True)

    def _window(self, ticks: np.ndarray) -> np.ndarray:
        lo = -np.inf if self.opts.start is None else round(self.opts.start / self.dt)
        hi = np.inf if self.opts.end is None else round(self.opts.end / self.dt)
        return (ticks >= lo) & (ticks <= hi)

    def send(self, b: Batch) -> None:
        keep = self._window(b.ticks)
        if not keep.any():
            return
        rows_all = np.flatnonzero(keep)
        lo, hi = int(b.ticks[rows_all[0]]), int(b.ticks[rows_all[-1]])
        k = max(1, self.opts.every)
        global_rows = self.rows_seen + np.arange(len(rows_all))
        rows = rows_all[global_rows % k == 0]
        self.rows_seen += len(rows_all)
        self._catch_up(b.events.filter(pl.col("tick") < lo), lo)
        ev = b.events.filter((pl.col("tick") >= lo) & (pl.col("tick") <= hi))
        self._world_changes(ev, lo)
        self._future_work(ev)
        if len(rows):
            self._robots(b.ticks[rows], {key: v[rows] for key, v in b.arrays.items()})
            self.ticks_sent += len(rows)
        if self.opts.messages:
            self._messages(b, lo, hi)
        self._events(ev)

    # -- pieces --
    def _robots(self, ticks: np.ndarray, a: dict) -> None:
        st, dt, names, radius = self.stream, self.dt, self.names, self.radius
        idx = times(ticks, dt)
        trails = self.opts.trails
        if trails:
            hist = np.concatenate([self.trail_tail, np.stack([a["x"], a["y"]], 2)], 0)
            span = max(2, int(TRAIL_SECONDS / dt / max(1, self.opts.every)))
            self.trail_tail = hist[-span:]
        f = self.opts.follow
        if f is not None:
            if not 0 <= f < self.n:
                raise ValueError(f"--follow: ids go from 0 to {self.n - 1}")
            xyz = np.stack([a["x"][:, f], a["y"][:, f], np.zeros(len(ticks), np.float32)], 1)
            flip = np.tile(np.array([1.0, -1.0, 1.0], np.float32), (len(ticks), 1))  # undo /world's
            st.send_columns("/world/follow", indexes=idx,                          # y-flip: north up
                            columns=rr.Transform3D.columns(translation=xyz, scale=flip))
        # (robots, ticks, 2) positions and heading vectors, computed once for all robots
        xy_all = np.ascontiguousarray(np.stack([a["x"].T, a["y"].T], 2), dtype=np.float32)
        th = a["theta"].T
        vec_all = np.ascontiguousarray(np.stack([np.cos(th), np.sin(th)], 2) * (radius * 1.8),
                                       dtype=np.float32)
        for i in self.robots.tolist():
            xy, vec = xy_all[i], vec_all[i]
            s = a["state"][:, i]
            path = f"/world/robots/{i}"
            colours = self.palette[s]
            # pose, state colour and heading in one call: the disc and its arrow share the entity
            st.send_columns(path, indexes=idx, columns=[
                *rr.Points2D.columns(positions=xy, colors=colours),
                *rr.Arrows2D.columns(origins=xy, vectors=vec, colors=colours)])
            ch = np.flatnonzero(np.diff(s.astype(np.int16), prepend=self.last_state[i]))
            self.last_state[i] = s[-1]
            if len(ch):
                labels = [f"{i} {self.roles[v]}" for v in s[ch].tolist()]
                st.send_columns(path, indexes=times(ticks[ch], dt), columns=rr.Points2D.columns(labels=labels))
                st.send_columns(f"/states/{i}", indexes=times(ticks[ch], dt),
                                columns=rr.StateChange.columns(state=[names[v] for v in s[ch].tolist()]))
        # one series per robot, all robots in one call per plot
        sel = self.robots
        st.send_columns("/plots/battery", indexes=idx,
                        columns=rr.Scalars.columns(scalars=a["battery"][:, sel].astype(np.float64)))
        st.send_columns("/plots/buffer", indexes=idx,
                        columns=rr.Scalars.columns(scalars=a["buffer"][:, sel].astype(np.float64)))
        if trails:
            self._trails(ticks, hist[:, sel], len(hist) - len(ticks))

    def _trails(self, ticks: np.ndarray, hist: np.ndarray, offset: int) -> None:
        """Once a simulated second, every robot's last TRAIL_SECONDS of path (sampled twice a
        second), as one entity with a strip per robot. Strips are one (rows x robots, points, 2)
        array - equal lengths, the first point repeated while the history is short - which Rerun
        converts in one go."""
        every = max(1, self.opts.every)
        per_s = max(1, int(round(1.0 / self.dt / every)))
        span = max(2, int(TRAIL_SECONDS / self.dt / every))
        rows = np.flatnonzero(ticks % (per_s * every) == 0)
        if not len(rows):
            return
        stride = max(1, per_s // 2)
        k = np.arange(span // stride + 1)[::-1] * stride  # how far back each point is
        idx = np.clip(offset + rows[:, None] - k[None, :], 0, None)  # (rows, points)
        strips = hist[idx]  # (rows, points, robots, 2)
        n_rob = strips.shape[2]
        strips = np.ascontiguousarray(strips.transpose(0, 2, 1, 3).reshape(-1, len(k), 2), dtype=np.float32)
        self.stream.send_columns("/world/trails", indexes=times(ticks[rows], self.dt),
                                 columns=rr.LineStrips2D.columns(
                                     strips=strips, radii=np.full(len(strips), 0.01, np.float32),
                                     colors=np.full(len(strips), 0x7F7F7F80, np.uint32)).partition(
                                         np.full(len(rows), n_rob)))

    def _messages(self, b: Batch, lo: int, hi: int) -> None:
        msgs = b.messages
        if not msgs.height:
            return
        # numpy masks over the columns: a DataFrame filter per type went through polars' lazy engine
        tick = msgs["tick"].to_numpy()
        sender, receiver = msgs["sender"].to_numpy(), msgs["receiver"].to_numpy()
        keep = (msgs["status"] == "delivered").to_numpy() & (tick >= lo) & (tick <= hi)
        if self.opts.robots is not None:
            keep &= np.isin(sender, self.robots) | np.isin(receiver, self.robots)
        if not keep.any():
            return
        types = np.array(msgs["type"].to_list(), dtype=object)
        row_of_tick = {int(t): k for k, t in enumerate(b.ticks.tolist())}
        x_all, y_all = b.arrays["x"], b.arrays["y"]
        for mtype in sorted(set(types[keep].tolist())):
            sel = np.flatnonzero(keep & (types == mtype))
            sel = sel[np.argsort(tick[sel], kind="stable")]
            t, s, r = tick[sel], sender[sel], receiver[sel]
            rows = np.array([row_of_tick[v] for v in t.tolist()])
            o = np.stack([x_all[rows, s], y_all[rows, s]], 1)
            v = np.stack([x_all[rows, r], y_all[rows, r]], 1) - o
            uniq, counts = np.unique(t, return_counts=True)
            colour = pack_rgba(np.array([(*MESSAGE_COLOURS.get(mtype, FALLBACK), 200)], np.uint8))[0]
            self.stream.send_columns(f"/world/messages/{mtype}", indexes=times(uniq, self.dt),
                                     columns=rr.Arrows2D.columns(
                                         origins=o.astype(np.float32), vectors=v.astype(np.float32),
                                         colors=np.full(len(t), colour, np.uint32),
                                         radii=np.full(len(t), 0.015, np.float32)).partition(counts))

    def _events(self, ev: pl.DataFrame) -> None:
        if not ev.height:
            return
        ticks = ev["tick"].to_numpy()
        if np.any(np.diff(ticks) < 0):
            ev = ev.sort("tick", maintain_order=True)
        kinds = ev["kind"].to_list()
        texts = [f"{k} robot {r} {d}" if r >= 0 else f"{k} {d}"
                 for k, r, d in zip(kinds, ev["robot"].to_list(), ev["data"].to_list(), strict=True)]
        levels = ["WARN" if k in ("robot_dead", "data_lost", "stuck", "handoff_failed") else "INFO"
                  for k in kinds]
        uniq, counts = np.unique(ev["tick"].to_numpy(), return_counts=True)
        self.stream.send_columns("/events", indexes=times(uniq, self.dt),
                                 columns=rr.TextLog.columns(text=texts, level=levels).partition(counts))
        per_role: dict[str, tuple[list, list]] = {"gatherer": ([], []), "relayer": ([], [])}
        for tk, _, info in event_rows(ev, "deposit"):
            self.deposits[info["role"]] += int(info["units"])
            per_role[info["role"]][0].append(tk)
            per_role[info["role"]][1].append(float(self.deposits[info["role"]]))
        for role, (tk, cum) in per_role.items():
            if tk:
                self.stream.send_columns(f"/plots/deposits/{role}", indexes=times(np.array(tk), self.dt),
                                         columns=rr.Scalars.columns(scalars=np.array(cum)))


def send_recording(stream: rr.RecordingStream, rec: Recording, opts: ReplayOptions) -> dict:
    """Everything of one recording into `stream`: one batch for a small file, a batch per
    chunk for a big one (the drawer carries its state from batch to batch, as live does)."""
    if not rec.ticks:
        raise ValueError("the recording holds no ticks")
    drawer = Drawer(stream, rec.world, rec.vocabulary, rec.dt, opts, rec.n_robots)
    if not drawer._window(np.arange(rec.ticks)).any():
        window = (f"from {opts.start:g} s on" if opts.end is None else
                  f"before {opts.end:g} s" if opts.start is None else
                  f"between {opts.start:g} s and {opts.end:g} s")
        raise ValueError(f"no ticks {window}: the recording holds 0 to "
                         f"{(rec.ticks - 1) * rec.dt:g} s")
    for batch in rec.iter_batches():
        drawer.send(batch)
    return {"ticks": drawer.ticks_sent, "robots": len(drawer.robots)}
