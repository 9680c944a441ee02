"""The static world: arena, grid, sinks, docks, exchange points, blobs, start slots."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarmlog.sim.config import Config, ConfigError


@dataclass(frozen=True)
class World:
    side: float
    cell: float
    grid: int  # cells per side; cell id = row * grid + col
    sinks: np.ndarray  # (k, 2)
    docks: np.ndarray
    exchange_points: np.ndarray
    blob_cells: np.ndarray  # (b,) int, distinct
    blob_xy: np.ndarray  # (b, 2)
    blob_colour: np.ndarray  # (b,) int index into colours
    colours: tuple[str, ...]
    slots: np.ndarray  # (n, 2) start slot of each robot

    @property
    def n_cells(self) -> int:
        return self.grid * self.grid


def start_slots(cfg: Config, side: float, sinks: np.ndarray, docks: np.ndarray) -> np.ndarray:
    """Rows along the south wall, centred on the arena's middle, keeping clear of sinks and docks.

    Candidates are ordered row by row, then outward from the centre. No slot lies in the
    corridor north of a sink or dock (|x - station x| < robots.slot_keepout): robots parked at
    the end of a run never wall off a sink or the dock.
    """
    r = cfg.robots
    sp = r.slot_spacing
    margin = max(r.radius * 2, sp / 2)
    per_row_fit = int((side - 2 * margin) // sp) + 1
    per_row = per_row_fit if r.slots_per_row is None else min(r.slots_per_row, per_row_fit)
    centre = side / 2
    # symmetric columns around the centre: +-sp/2, +-3sp/2, ...
    k = np.arange(per_row_fit + 2)
    offsets = np.empty(2 * len(k))
    offsets[0::2] = -(k + 0.5) * sp
    offsets[1::2] = (k + 0.5) * sp
    xs = centre + offsets
    xs = xs[(xs >= margin - 1e-9) & (xs <= side - margin + 1e-9)]
    keep = np.vstack([sinks, docks])
    slots: list[tuple[float, float]] = []
    y = r.slot_first_row_y
    while len(slots) < r.count:
        if y > side - margin:
            raise ConfigError("robots.count: the start slots do not fit in the arena")
        row = 0
        for x in xs:
            if row >= per_row or len(slots) >= r.count:
                break
            if np.min(np.abs(keep[:, 0] - x)) < r.slot_keepout:
                continue
            slots.append((float(x), float(y)))
            row += 1
        y += sp
    return np.array(slots, dtype=np.float64)


def build_world(cfg: Config, rng: np.random.Generator) -> World:
    side = float(cfg.arena.side)
    grid = int(side // cfg.arena.cell)
    n_cells = grid * grid
    n_blobs = int(cfg.world.blobs)
    cells = np.sort(rng.choice(n_cells, size=n_blobs, replace=False)).astype(np.int64)
    jitter = rng.random((n_blobs, 2))
    col, row = cells % grid, cells // grid
    xy = np.stack([(col + jitter[:, 0]) * cfg.arena.cell, (row + jitter[:, 1]) * cfg.arena.cell], 1)
    colour = rng.integers(0, len(cfg.world.colours), size=n_blobs)
    sinks = np.array(cfg.world.sinks, dtype=np.float64)
    docks = np.array(cfg.world.docks, dtype=np.float64)
    return World(
        side=side, cell=cfg.arena.cell, grid=grid, sinks=sinks, docks=docks,
        exchange_points=np.array(cfg.world.exchange_points, dtype=np.float64),
        blob_cells=cells, blob_xy=xy, blob_colour=colour.astype(np.int64),
        colours=tuple(cfg.world.colours), slots=start_slots(cfg, side, sinks, docks),
    )
