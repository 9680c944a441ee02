"""The grids the neighbourhood kernels walk (numba): a cell list (the radio's and the field's
order) and the chained cells of steering's pair search."""

from __future__ import annotations

import math

import numpy as np

from swarmlog.numba_setup import njit

FINE = 2.0  # per_side of a fine cell list: up to 4 cells per robot


@njit(cache=True)
def grid_side(n, side, min_cell, per_side):
    """Cells along a side of the cell list: no smaller than `min_cell` and at most
    per_side x sqrt(N) + 1 of them (so building the list stays O(N))."""
    return max(1, min(int(side / min_cell), int(per_side * math.sqrt(n)) + 1))


@njit(cache=True)
def cell_list(pos, side, min_cell, per_side=1.0):
    """Uniform grid over the arena, cells no smaller than `min_cell` (so neighbours within it
    are in the 3x3 block): about one per robot (per_side 1), or up to per_side**2 per robot
    (a fine list: fewer far robots to look at in a crowd; the array of cell starts grows as
    per_side**2 x N). Returns (ncell, cx, cy, start, order): robots of cell c are
    order[start[c]:start[c+1]], by id."""
    n = pos.shape[0]
    ncell = grid_side(n, side, min_cell, per_side)
    cell_size = side / ncell
    cx = np.empty(n, np.int64)
    cy = np.empty(n, np.int64)
    start = np.zeros(ncell * ncell + 1, np.int64)
    for i in range(n):
        a = min(max(int(pos[i, 0] / cell_size), 0), ncell - 1)
        b = min(max(int(pos[i, 1] / cell_size), 0), ncell - 1)
        cx[i] = a
        cy[i] = b
        start[b * ncell + a + 1] += 1
    for k in range(1, ncell * ncell + 1):
        start[k] += start[k - 1]
    order = np.empty(n, np.int64)
    fill = start.copy()
    for i in range(n):
        c = cy[i] * ncell + cx[i]
        order[fill[c]] = i
        fill[c] += 1
    return ncell, cx, cy, start, order


PAIR_CELLS = 8.0  # per_side cap of the pair search's cells: up to 64 cells a robot
CELL_SLACK = 1e-6  # a pair cell is this share wider than the cut, so rounding in x / size
# never puts two robots within the cut two cells apart


def pair_grid(n: int, side: float, cut: float) -> np.ndarray:
    """The grid of chain heads `pairs_in` searches (all -1): cells along a side of about the
    cut's size, as fine as PAIR_CELLS allows, never smaller than the cut. Made once for a run
    (motion.steer_grid)."""
    nc = max(1, min(int(side / (cut * (1.0 + CELL_SLACK))), int(PAIR_CELLS * math.sqrt(n)) + 1))
    return np.full((nc, nc), -1, np.int32)


@njit(cache=True)
def pairs_in(pos, side, cut, head):
    """Every pair of robots i < j within `cut` of each other (squared distance of the
    difference <= cut**2), as two arrays (first, second), by i ascending (by j's cell, then
    id, after that): the one neighbour search of proximity and the field, whose results do
    not depend on the order within an i (proximity's hits are a set; the field puts each i's
    pairs in its own order). Over `head`, a pair_grid that is all -1 on entry and is so
    again on return (steering keeps one for the run: clearing a grid of the cut's size each
    tick cost more than the search). Each cell chains its robots by id (head, then
    nxt); a robot's neighbours are in the chains of its 3x3 block, the cells being no
    smaller than the cut. Cells of the cut's size keep a crowd's far robots out of the
    block: over cells of one robot each (cell_list's), a clustered swarm at N = 1,000 looked
    at some 15 robots for each it found."""
    n = pos.shape[0]
    nc = head.shape[0]
    size = side / nc
    if size < cut and nc > 1:  # (one cell: the whole arena is everyone's block)
        raise ValueError("pairs_in: the grid's cells are smaller than the cut")
    cx = np.empty(n, np.int64)
    cy = np.empty(n, np.int64)
    nxt = np.empty(n, np.int32)
    for i in range(n - 1, -1, -1):  # pushed from the top id down: each chain ascends by id
        a = min(max(int(pos[i, 0] / size), 0), nc - 1)
        b = min(max(int(pos[i, 1] / size), 0), nc - 1)
        cx[i] = a
        cy[i] = b
        nxt[i] = head[b, a]
        head[b, a] = i
    cap = 8 * n + 16
    while True:  # the buffers are never reassigned inside the walk: numba keeps it tight
        first = np.empty(cap, np.int64)
        second = np.empty(cap, np.int64)
        m = _chains_within(pos, cut * cut, nc, cx, cy, head, nxt, first, second)
        if m >= 0:
            break
        cap *= 4
    for i in range(n):
        head[cy[i], cx[i]] = -1
    return first[:m], second[:m]


@njit(cache=True)
def _chains_within(pos, r2, nc, cx, cy, head, nxt, first, second):
    """pairs_in's walk into the buffers; returns how many pairs, or -1 when they do not fit
    (an array reassigned inside this loop would make numba count references on every access)."""
    cap = first.shape[0]
    m = 0
    for i in range(pos.shape[0]):
        x, y = pos[i, 0], pos[i, 1]
        a0, b0 = cx[i], cy[i]
        for b in range(max(b0 - 1, 0), min(b0 + 2, nc)):
            for a in range(max(a0 - 1, 0), min(a0 + 2, nc)):
                j = head[b, a]
                while j >= 0:
                    if j > i:
                        dx = pos[j, 0] - x
                        dy = pos[j, 1] - y
                        if dx * dx + dy * dy <= r2:
                            if m == cap:
                                return -1
                            first[m] = i
                            second[m] = j
                            m += 1
                    j = nxt[j]
    return m


@njit(cache=True, inline="always")
def near_of(i, pos, r2, ncell, cx, cy, start, order, out, m):
    """Every other robot within reach of robot i (squared distance of the difference <= r2),
    in the walk's order over its 3x3 block of the cell list (the block's cells that lie in the
    grid, row by row; by id inside each), into out[m:]. Every neighbour within the cell size
    is in the block. Returns the new count, or -1 when out is full. The radio's walk
    (search.radio_rows, which sorts each row by id)."""
    cap = out.shape[0]
    x, y = pos[i, 0], pos[i, 1]
    a0, b0 = cx[i], cy[i]
    for b in range(max(b0 - 1, 0), min(b0 + 2, ncell)):
        for a in range(max(a0 - 1, 0), min(a0 + 2, ncell)):
            c = b * ncell + a
            for k in range(start[c], start[c + 1]):
                j = order[k]
                if j == i:
                    continue
                dx = pos[j, 0] - x
                dy = pos[j, 1] - y
                if dx * dx + dy * dy <= r2:
                    if m == cap:
                        return -1
                    out[m] = j
                    m += 1
    return m
