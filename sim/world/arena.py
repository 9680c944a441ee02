"""The static world: arena, grid, sinks, docks, exchange points, blobs, start slots."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarmlog.sim.config import Config, ConfigError

STATION_CLEARANCE = 2.5  # m: the approach to a sink or dock, where nobody waits or hands off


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
    slot_tile: np.ndarray  # (n,) the tile each slot lies in (0 in the thesis world)
    home_slots: np.ndarray  # (h, 2) where robots may park: the start slots, then spares (tiled)
    home_tile: np.ndarray  # (h,)

    @property
    def stations(self) -> np.ndarray:
        """Sinks, then docks, (k, 2) float64."""
        return np.vstack([self.sinks, self.docks]).astype(np.float64)


def _tile_slots(cfg: Config, side: float, stations: np.ndarray, count: int) -> np.ndarray:
    """`count` slots of one (tile of the) arena in its own coordinates: rows along its south
    edge, centred on its middle, keeping clear of its sinks and docks. Candidates are ordered
    row by row, then outward from the centre. No slot lies in the corridor north of a sink or
    dock (|x - station x| < robots.slot_keepout): parked robots never wall a station off."""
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
    slots: list[tuple[float, float]] = []
    y = r.slot_first_row_y
    while len(slots) < count:
        if y > side - margin:
            raise ConfigError("robots.count: the start slots do not fit in the arena")
        row = 0
        for x in xs:
            if row >= per_row or len(slots) >= count:
                break
            if len(stations) and np.min(np.abs(stations[:, 0] - x)) < r.slot_keepout:
                continue
            slots.append((float(x), float(y)))
            row += 1
        y += sp
    return np.array(slots, dtype=np.float64).reshape(-1, 2)


HOME_SPARE = 0.5  # a tiled world's home blocks hold this many more slots than robots start there


def start_slots(cfg: Config, side: float, sinks: np.ndarray, docks: np.ndarray):
    """Every robot's start slot: robot i starts in tile i mod T (T tiles; 1 in the thesis
    world), in that tile's slot i // T. Returns the start slots (n, 2) and their tiles (n,),
    and the home slots where robots may park, with theirs: the start slots and, in a tiled
    world (where robots end in other tiles than they started in), spare slots in every block."""
    tile, k = float(cfg.arena.tile), int(cfg.arena.tiles)
    n, t = cfg.robots.count, k * k
    stations = np.vstack([sinks, docks])
    slots = np.empty((n, 2))
    tiles = np.arange(n) % t
    spares, spare_tiles = [], []
    for j in range(t):
        ox, oy = tile * (j % k), tile * (j // k)
        local = stations[(stations[:, 0] >= ox) & (stations[:, 0] < ox + tile)
                         & (stations[:, 1] >= oy) & (stations[:, 1] < oy + tile)] - (ox, oy)
        mine = np.flatnonzero(tiles == j)
        extra = int(np.ceil(HOME_SPARE * len(mine))) if t > 1 else 0
        block = _tile_slots(cfg, tile, local, len(mine) + extra) + (ox, oy)
        slots[mine] = block[:len(mine)]
        spares.append(block[len(mine):])
        spare_tiles.append(np.full(extra, j))
    return slots, tiles, np.vstack([slots, *spares]), np.concatenate([tiles, *spare_tiles])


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
    slots, slot_tile, home, home_tile = start_slots(cfg, side, sinks, docks)
    return World(
        side=side, cell=cfg.arena.cell, grid=grid, sinks=sinks, docks=docks,
        exchange_points=np.array(cfg.world.exchange_points, dtype=np.float64),
        blob_cells=cells, blob_xy=xy, blob_colour=colour.astype(np.int64),
        colours=tuple(cfg.world.colours), slots=slots, slot_tile=slot_tile, home_slots=home,
        home_tile=home_tile,
    )
