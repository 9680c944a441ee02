"""The arena's entities: the static world (walls, grid, stations) and what changes in it over a
run (visited cells, remaining blobs, dynamic exchange points, energy transfers)."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
import rerun as rr

from swarmlog.recorder.reader import event_rows
from swarmlog.replay.timing import times

VISITED_RGBA = 0xB4DCF03C  # packed RGBA of a visited cell's box
XP_RGBA = 0xEE5253C8  # a dynamic exchange point (the fixed ones' red, more opaque)
ENERGY_RGBA = 0xE84393FF  # an energy transfer (the energy robots' task colour)


def send_static(stream: rr.RecordingStream, world: dict) -> None:
    s, g, c = world["side"], world["grid"], world["cell"]
    stream.log("/world", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
    corners = np.array([[0, 0], [s, 0], [s, s], [0, s], [0, 0]], dtype=np.float32)
    stream.log("/world/walls", rr.LineStrips2D([corners], colors=[(30, 30, 30)], radii=0.03),
               static=True)
    lines = [[[k * c, 0], [k * c, g * c]] for k in range(g + 1)]
    lines += [[[0, k * c], [g * c, k * c]] for k in range(g + 1)]
    stream.log("/world/grid", rr.LineStrips2D(lines, colors=[(220, 220, 220)], radii=0.005),
               static=True)
    fixed = [("sinks", "sinks", (95, 39, 205)), ("docks", "docks", (254, 202, 87))]
    if world.get("exchange", "fixed") == "fixed":  # dynamic ones come with their events
        fixed.append(("exchange_points", "exchange_points", (238, 82, 83)))
    for name, key, colour in fixed:
        pts = np.array(world[key], dtype=np.float32)
        stream.log(f"/world/{name}", rr.Points2D(pts, radii=0.5 if name != "exchange_points" else 0.3,
                                                 colors=[(*colour, 90)],
                                                 labels=[f"{name[:-1]} {k}" for k in range(len(pts))]),
                   static=True)


def _snapshot(ticks: list[int], snaps: list, t: int, snap) -> None:
    """Add a snapshot at tick t; a later one at the same tick replaces it (one per tick)."""
    if ticks and ticks[-1] == t:
        snaps[-1] = snap
    else:
        ticks.append(t)
        snaps.append(snap)


class ArenaDrawing:
    """The Drawer's world half (replay/entities.py): state carried from batch to batch in the
    Drawer (visited cells, blobs alive, dynamic exchange points, deposits)."""

    def _catch_up(self, before: pl.DataFrame, lo: int) -> None:
        """Events before the --from window: fold them into the state, draw that state at lo."""
        if not before.height:
            return
        for kind, d in zip(before["kind"].to_list(), before["data"].to_list(), strict=True):
            if kind == "cell_visited":
                self.visited.append(json.loads(d)["cell"])
            elif kind in ("blob_sensed", "loss_noticed"):  # a lost unit's blob is there again
                self.blob_alive[self.blob_index[json.loads(d)["cell"]]] = kind == "loss_noticed"
            elif kind == "exchange_point":
                info = json.loads(d)
                self.dynamic_xps.append((info["x"], info["y"]))
            elif kind == "deposit":
                info = json.loads(d)
                self.deposits[info["role"]] += int(info["units"])
        if self.visited:
            self._send_visited([lo], [np.array(self.visited)])

    def _send_visited(self, ticks: list[int], snapshots: list[np.ndarray]) -> None:
        """The visited cells as boxes, one snapshot (array of cell ids) per tick."""
        g, c = self.grid, self.cell
        ids = np.concatenate(snapshots)
        centres = np.stack([(ids % g + 0.5) * c, (ids // g + 0.5) * c], 1).astype(np.float32)
        self.stream.send_columns("/world/cells/visited", indexes=times(np.array(ticks), self.dt),
                                 columns=rr.Boxes2D.columns(
                                     centers=centres, half_sizes=np.full_like(centres, c / 2 * 0.96),
                                     colors=np.full(len(centres), VISITED_RGBA, np.uint32)).partition(
                                         [len(x) for x in snapshots]))

    def _world_changes(self, ev: pl.DataFrame, first_tick: int) -> None:
        st, dt = self.stream, self.dt
        snap_t, snaps = [], []
        for t, _, d in event_rows(ev, "cell_visited"):
            self.visited.append(d["cell"])
            _snapshot(snap_t, snaps, t, np.array(self.visited))
        if snap_t:
            self._send_visited(snap_t, snaps)
        snap_t, idx = [], []
        if not self.blobs_sent:
            snap_t.append(first_tick)
            idx.append(np.flatnonzero(self.blob_alive))
            self.blobs_sent = True
        blob_ev = ev.filter(pl.col("kind").is_in(["blob_sensed", "loss_noticed"]))
        for t, kind, d in zip(blob_ev["tick"].to_list(), blob_ev["kind"].to_list(),
                              blob_ev["data"].to_list(), strict=True):
            self.blob_alive[self.blob_index[json.loads(d)["cell"]]] = kind == "loss_noticed"
            _snapshot(snap_t, idx, t, np.flatnonzero(self.blob_alive))
        if snap_t:
            sel = np.concatenate(idx).astype(np.int64)
            st.send_columns("/world/blobs", indexes=times(np.array(snap_t), dt),
                            columns=rr.Points2D.columns(
                                positions=self.blob_xy[sel], radii=np.full(len(sel), 0.12, np.float32),
                                colors=self.blob_rgba[sel]).partition([len(i) for i in idx]))

    def _future_work(self, ev: pl.DataFrame) -> None:
        """Dynamic exchange points (every point chosen so far, from its request on) and energy
        transfers (an arrow from the energy robot to the robot it charged, at the transfer)."""
        st, dt = self.stream, self.dt
        snap_t, snaps = [], []
        for t, _, d in event_rows(ev, "exchange_point"):
            self.dynamic_xps.append((d["x"], d["y"]))
            _snapshot(snap_t, snaps, t, np.array(self.dynamic_xps, np.float32))
        if snap_t:
            st.send_columns("/world/exchange_points", indexes=times(np.array(snap_t), dt),
                            columns=rr.Points2D.columns(
                                positions=np.concatenate(snaps),
                                radii=np.full(sum(len(s) for s in snaps), 0.2, np.float32),
                                colors=np.full(sum(len(s) for s in snaps), XP_RGBA, np.uint32),
                            ).partition([len(s) for s in snaps]))
        rows = event_rows(ev, "energy_transferred")
        if rows:
            o = np.array([[d["x"], d["y"]] for _, _, d in rows], np.float32)
            v = np.array([[d["to_x"], d["to_y"]] for _, _, d in rows], np.float32) - o
            labels = [f"{r} -> {d['to']}: {d['energy']:.1f}" for _, r, d in rows]
            uniq, counts = np.unique(np.array([t for t, _, _ in rows]), return_counts=True)
            st.send_columns("/world/energy_transfers", indexes=times(uniq, dt),
                            columns=rr.Arrows2D.columns(
                                origins=o, vectors=v, labels=labels,
                                colors=np.full(len(rows), ENERGY_RGBA, np.uint32),
                                radii=np.full(len(rows), 0.04, np.float32)).partition(counts))

