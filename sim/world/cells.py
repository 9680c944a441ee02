"""The shared table of visited and claimed cells, with a nearest-free-cell index."""

from __future__ import annotations

import numpy as np

from swarmlog.numba_setup import bind
from swarmlog.sim.kernels import search
from swarmlog.sim.world.arena import STATION_CLEARANCE, World


class CellTable:
    """Global cell table, as the thesis's loop functions provide it.

    A cell is free while it is neither visited nor claimed. `nearest` returns the free cell
    whose centre is nearest (Euclidean, ties by lowest cell id), through blocks of cells with
    free counts, searched ring by ring around the point's own block (search.nearest_free_block),
    so a query costs the blocks near the point and the cells of those it opens, not O(cells).
    """

    def __init__(self, world: World, block: int = 8):
        g = world.grid
        n = g * g
        self.grid, self.n = g, n
        self.visited = np.zeros(n, dtype=bool)
        self.free = np.ones(n, dtype=bool)
        self.blob = np.full(n, -1, dtype=np.int64)
        self.blob[world.blob_cells] = world.blob_colour
        self.nfree = n
        self.nvisited = 0
        self._k_nearest = None  # (numba_setup.bind)
        ids = np.arange(n)
        self.cell = world.cell
        self.stations = world.stations
        self.homes = np.asarray(world.home_slots, dtype=np.float64).reshape(-1, 2)
        self.cx = (ids % g + 0.5) * world.cell
        self.cy = (ids // g + 0.5) * world.cell
        # one cell's reads (the FSM's centre and blob_at, the engine's take_blob), through
        # memoryviews of the arrays: a Python number straight away (a numpy scalar made into
        # one cost twice as much, at every dispatch)
        self._cx, self._cy, self._blob = memoryview(self.cx), memoryview(self.cy), memoryview(self.blob)
        nb = -(-g // block)
        self.side_blocks, self.block_width = nb, block * world.cell  # (block (i, j): id j * nb + i)
        self.block_of = (ids // g // block) * nb + (ids % g) // block
        order = np.argsort(self.block_of, kind="stable")
        self.by_block = order  # cell ids grouped by block, ascending inside each block
        counts = np.bincount(self.block_of, minlength=nb * nb)
        self.block_start = np.concatenate([[0], np.cumsum(counts)])
        self.block_free = counts.astype(np.int64)
        # the updates' reads and writes of one cell, through memoryviews too (half a numpy item's
        # cost; claim, visit and release run in most decisions)
        self._free, self._visited = memoryview(self.free), memoryview(self.visited)
        self._block_of, self._block_free = memoryview(self.block_of), memoryview(self.block_free)
        bid = self.block_of[order]
        self.bxmin = np.full(nb * nb, np.inf)
        self.bxmax = np.full(nb * nb, -np.inf)
        self.bymin = np.full(nb * nb, np.inf)
        self.bymax = np.full(nb * nb, -np.inf)
        np.minimum.at(self.bxmin, bid, self.cx[order])
        np.maximum.at(self.bxmax, bid, self.cx[order])
        np.minimum.at(self.bymin, bid, self.cy[order])
        np.maximum.at(self.bymax, bid, self.cy[order])

    # -- queries (the FSM's CellQuery) --
    def centre(self, cell: int) -> tuple[float, float]:
        return (self._cx[cell], self._cy[cell])

    def free_count(self) -> int:
        return self.nfree

    def blob_at(self, cell: int) -> int:
        return self._blob[cell]

    def all_visited(self) -> bool:
        return self.nvisited == self.n

    def unvisited(self) -> int:
        return self.n - self.nvisited

    def nearest(self, x: float, y: float, exclude: int = -1) -> int:
        """The free cell nearest (x, y) other than `exclude`, or -1. Read-only."""
        if self.nfree == 0 or (self.nfree == 1 and exclude >= 0 and self._free[exclude]):
            return -1
        a = (float(x), float(y), int(exclude), self.free, self.cx, self.cy, self.by_block,
             self.block_start, self.block_free, self.bxmin, self.bxmax, self.bymin, self.bymax,
             self.side_blocks, self.block_width)
        return (self._k_nearest or bind(self, "_k_nearest", search.nearest_free_block, a))(*a)

    # -- updates (applied by the engine in robot-id order) --
    def _set_free(self, cell: int, value: bool) -> None:
        if self._free[cell] is not value:
            self._free[cell] = value
            delta = 1 if value else -1
            self.nfree += delta
            self._block_free[self._block_of[cell]] += delta

    def claim(self, cell: int) -> bool:
        if not self._free[cell]:
            return False
        self._set_free(cell, False)
        return True

    def release(self, cell: int) -> None:
        if not self._visited[cell]:
            self._set_free(cell, True)

    def visit(self, cell: int) -> None:
        if not self._visited[cell]:
            self._visited[cell] = True
            self.nvisited += 1
        self._set_free(cell, False)

    def take_blob(self, cell: int) -> int:
        colour = self._blob[cell]
        self._blob[cell] = -1
        return colour

    def revisit(self, cell: int, colour: int) -> None:
        """A unit read from this cell was lost: the cell is to be visited again, its blob (the
        physical thing the data was read from) sensed again (recovery.enabled)."""
        if self._visited[cell]:
            self._visited[cell] = False
            self.nvisited -= 1
        self._blob[cell] = colour
        self._set_free(cell, True)

    def handoff_cell(self, x: float, y: float, avoid: tuple[tuple[float, float], ...] = ()) -> int:
        """The cell nearest (x, y) (ties: lowest id) that suits a hand-off (task.exchange =
        dynamic): at least STATION_CLEARANCE from every sink and dock, HANDOFF_SPACING
        from every home slot (parked robots) and from each point in `avoid` (other hand-offs);
        searched in a window around the point, -1 if none qualifies there."""
        g, c = self.grid, self.cell
        col, row = min(max(int(x // c), 0), g - 1), min(max(int(y // c), 0), g - 1)
        for w in HANDOFF_WINDOWS:
            cols = np.arange(max(col - w, 0), min(col + w, g - 1) + 1)
            rows = np.arange(max(row - w, 0), min(row + w, g - 1) + 1)
            ids = (rows[:, None] * g + cols[None, :]).ravel()
            cx, cy = self.cx[ids], self.cy[ids]
            ok = _clear(cx, cy, self.stations, STATION_CLEARANCE)
            ok &= _clear(cx, cy, self.homes, HANDOFF_SPACING)
            if avoid:
                ok &= _clear(cx, cy, np.asarray(avoid, dtype=np.float64), HANDOFF_SPACING)
            if ok.any():
                ids, d2 = ids[ok], (cx[ok] - x) ** 2 + (cy[ok] - y) ** 2
                return int(ids[np.lexsort((ids, d2))[0]])
        return -1


HANDOFF_SPACING = 1.0  # m from a home slot or another open hand-off point
HANDOFF_WINDOWS = (2, 6)  # cells either side of the wanted point searched, then a wider window


def _clear(x: np.ndarray, y: np.ndarray, pts: np.ndarray, r: float) -> np.ndarray:
    """Which of the points (x, y) lie at least r from every one of pts."""
    if not len(pts):
        return np.ones(len(x), dtype=bool)
    d2 = (pts[:, 0][None, :] - x[:, None]) ** 2 + (pts[:, 1][None, :] - y[:, None]) ** 2
    return ~np.any(d2 < r * r, axis=1)


class HomeSlots:
    """The start slots beside the sinks, shared as the thesis's loop functions share the cell
    table: where robots park when they terminate.

    A terminating robot takes the first free slot, in the start order (rows from the wall
    outward, each from the centre outward), whose column has no taken slot farther from the
    wall: it never has to pass between parked robots to reach its slot, so the parked block
    fills from the wall out and never boxes anybody in.
    """

    def __init__(self, slots: np.ndarray, spacing: float, tiles: np.ndarray | None = None,
                 tile: float = 0.0):
        self.xy = slots
        self.taken = np.zeros(len(slots), dtype=bool)
        self.spacing = spacing
        self.tile_of = np.zeros(len(slots), np.int64) if tiles is None else tiles
        self.tile = tile  # side of a tile (a tiled world has a home block in every tile)
        t = int(self.tile_of.max()) + 1 if len(slots) else 1
        self.centres = np.array([self.xy[self.tile_of == j].mean(axis=0) if np.any(self.tile_of == j)
                                 else (np.inf, np.inf) for j in range(t)]).reshape(-1, 2)
        self.by_tile = np.argsort(self.tile_of, kind="stable")  # slots tile by tile, ascending
        self.tile_start = np.concatenate([[0], np.cumsum(np.bincount(self.tile_of, minlength=t))])
        self.free_in_tile = np.diff(self.tile_start)  # each tile's free slots (all, at first)
        self._k_choose = None  # (numba_setup.bind)

    def position(self, slot: int) -> tuple[float, float]:
        return (float(self.xy[slot, 0]), float(self.xy[slot, 1]))

    def choose(self, x: float = 0.0, y: float = 0.0) -> int:
        """The slot a robot at (x, y) that terminates now should take (-1: none left): in the
        nearest home block that has one free (one compiled call: search.home_slot)."""
        a = (self.taken, self.free_in_tile, self.by_tile, self.tile_start, self.xy, self.centres,
             float(x), float(y), float(self.spacing))
        return (self._k_choose or bind(self, "_k_choose", search.home_slot, a))(*a)

    def claim(self, slot: int) -> None:
        self._set_taken(slot, True)

    def release(self, slot: int) -> None:
        self._set_taken(slot, False)

    def _set_taken(self, slot: int, value: bool) -> None:
        """As CellTable._set_free: the slot's flag and its tile's free count, together."""
        if bool(self.taken[slot]) is not value:
            self.taken[slot] = value
            self.free_in_tile[self.tile_of[slot]] += -1 if value else 1

    def set_taken(self, taken: np.ndarray) -> None:
        """Which slots are taken, all at once (tests set up a table so)."""
        self.taken[:] = taken
        self.free_in_tile = np.bincount(self.tile_of[~self.taken], minlength=len(self.centres))
