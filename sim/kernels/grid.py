"""The uniform cell list every neighbourhood kernel walks (numba)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def cell_list(pos, side, min_cell):
    """Uniform grid over the arena, cells no smaller than `min_cell` (so neighbours within it
    are in the 3x3 block) and about one per robot (so building it is O(N)). Returns
    (ncell, cx, cy, start, order): robots of cell c are order[start[c]:start[c+1]], by id."""
    n = pos.shape[0]
    ncell = max(1, min(int(side / min_cell), int(math.sqrt(n)) + 1))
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


@njit(cache=True, inline="always")
def block(x, y, ncell, cells):
    """The cells of the 3x3 block around cell (x, y) that lie in the grid, row by row, into
    `cells`; returns how many. Every neighbour within the cell size is in one of them."""
    m = 0
    for b in range(y - 1, y + 2):
        if 0 <= b < ncell:
            for a in range(x - 1, x + 2):
                if 0 <= a < ncell:
                    cells[m] = b * ncell + a
                    m += 1
    return m
