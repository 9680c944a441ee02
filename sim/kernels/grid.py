"""The uniform cell list every neighbourhood kernel walks (numba)."""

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


@njit(cache=True)
def close_pairs(pos, side, cut):
    """Every pair of robots i < j within `cut` of each other (squared distance of the
    difference <= cut**2), as two arrays (first, second): by i ascending, then in the walk's
    order over a fine cell list (cells no smaller than `cut`). The one neighbour search of
    proximity, the field and the radio."""
    ncell, cx, cy, counts, order = cell_list(pos, side, cut, FINE)
    cap = 8 * pos.shape[0] + 16
    while True:  # the buffers are never reassigned inside the walk: numba keeps it tight
        first = np.empty(cap, np.int64)
        second = np.empty(cap, np.int64)
        m = _pairs_within(pos, cut * cut, ncell, cx, cy, counts, order, first, second)
        if m >= 0:
            return first[:m], second[:m]
        cap *= 4


@njit(cache=True)
def _pairs_within(pos, r2, ncell, cx, cy, counts, order, first, second):
    """close_pairs' walk into the buffers; returns how many pairs, or -1 when they do not fit
    (an array reassigned inside this loop would make numba count references on every access)."""
    m = 0
    for i in range(pos.shape[0]):
        end = near_of(i, pos, r2, ncell, cx, cy, counts, order, True, second, m)
        if end < 0:
            return -1
        for k in range(m, end):  # (a slice assignment per robot cost more than the walk)
            first[k] = i
        m = end
    return m


@njit(cache=True, inline="always")
def near_of(i, pos, r2, ncell, cx, cy, start, order, above, out, m):
    """The robots within reach of robot i (squared distance of the difference <= r2), in the
    walk's order over its 3x3 block of the cell list (the block's cells that lie in the grid,
    row by row; by id inside each), into out[m:]: only those with ids above i when `above`
    (each pair once), else every other one. Every neighbour within the cell size is in the
    block. Returns the new count, or -1 when out is full. The one walk of close_pairs and the
    radio."""
    cap = out.shape[0]
    x, y = pos[i, 0], pos[i, 1]
    a0, b0 = cx[i], cy[i]
    for b in range(max(b0 - 1, 0), min(b0 + 2, ncell)):
        for a in range(max(a0 - 1, 0), min(a0 + 2, ncell)):
            c = b * ncell + a
            for k in range(start[c], start[c + 1]):
                j = order[k]
                if j == i or (above and j < i):
                    continue
                dx = pos[j, 0] - x
                dy = pos[j, 1] - y
                if dx * dx + dy * dy <= r2:
                    if m == cap:
                        return -1
                    out[m] = j
                    m += 1
    return m
