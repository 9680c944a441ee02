"""Compiled searches (numba): the radio's neighbourhoods and the spread of the persistent
messages through them, the nearest free cell through the cell table's blocks, and the stations
nearest a point. The radio's neighbourhoods walk grid.py's fine cell list (grid.near_of)."""

from __future__ import annotations

import numpy as np

from swarmlog.numba_setup import njit
from swarmlog.sim.kernels.exact import hypot
from swarmlog.sim.kernels.grid import FINE, cell_list, near_of

# the radio's neighbourhood buffers: room for this many neighbours a robot to start with, made
# this many times larger when a crowd overflows them (radio_rows here; persist_step's caller)
ROWS_PER_ROBOT, ROWS_GROWTH = 16, 4


@njit(cache=True, aot="(f8[:, :], f8, f8, b1[::1]) -> (i8[::1], i8[::1])")
def radio_rows(pos, comm_range, side, wanted):
    """CSR adjacency (indptr, indices) of robots within radio range, but only the rows of the
    robots in `wanted` (those that transmit this tick; the others' rows are empty), each row's
    neighbours sorted by id. A robot's neighbours are those whose squared distance of the
    difference is <= range**2, through grid.py's fine cell list."""
    n = pos.shape[0]
    ncell, cx, cy, start, order = cell_list(pos, side, comm_range, FINE)
    indptr = np.zeros(n + 1, np.int64)
    cap = ROWS_PER_ROBOT * (n + 1)
    while True:  # the buffer is never reassigned inside the walk: numba keeps it tight
        indices = np.empty(cap, np.int64)
        m = _rows_within(pos, comm_range * comm_range, ncell, cx, cy, start, order, wanted,
                         indptr, indices)
        if m >= 0:
            return indptr, indices[:m]
        cap *= ROWS_GROWTH


@njit(cache=True)
def _rows_within(pos, r2, ncell, cx, cy, start, order, wanted, indptr, indices):
    """radio_rows' walk into the buffer; returns how many entries, or -1 when they do not fit."""
    m = 0
    for i in range(pos.shape[0]):
        if wanted[i]:
            end = near_of(i, pos, r2, ncell, cx, cy, start, order, indices, m)
            if end < 0:
                return -1
            _insertion_sort(indices, m, end)
            m = end
        indptr[i + 1] = m
    return m


@njit(cache=True, inline="always")
def _insertion_sort(a, lo, hi):
    """Sort a[lo:hi] in place: a robot's few neighbours, where a call to sort per robot cost
    more than the sorting (distinct ids: the order is the same as any sort's)."""
    for k in range(lo + 1, hi):
        v = a[k]
        m = k - 1
        while m >= lo and a[m] > v:
            a[m + 1] = a[m]
            m -= 1
        a[m + 1] = v


@njit(cache=True, aot=(
    "(b1[::1], b1, i4[:, ::1], i8[::1], i8[::1], b1[::1], b1, f8[:, :], f8, f8, i8[::1], "
    "i8[::1], i8[::1], b1[:, ::1], i2[:, ::1], b1[::1], i8, i8[::1], i8[::1], i8[::1]) "
    "-> (i8, i8)"))
def persist_step(live, full, hold, hcount, fresh, wanted, ordinary, pos, comm_range, side,
                 indptr, indices, addressee, seen, hops, can_hear, hop_limit, best, reached,
                 status):
    """The radio's tick without loss, up to the messages' own hops (sim/world/radio.py
    _step_exact), in one call: who transmits (persist_senders, and the ordinary messages'
    frontiers the caller marked in `wanted`, `ordinary` if there are any), their rows of the
    radio's neighbourhoods into the caller's buffers (radio_rows, as it computes them: indptr
    (N + 1,), its first entry 0, and indices), and the persistent messages' spread
    (persist_spread, into `status`). Returns (entries of indices, rows whose status is set);
    (0, 0) when nobody transmits (nothing computed), and (-1, 0) when indices is too small
    (nothing spread: call again with a larger one). `wanted` is all False on return but for
    that last case: the caller keeps it so. One call for three, and no array handed back:
    at N = 20 the three calls and the two arrays radio_rows boxed cost more than their work."""
    if not (persist_senders(live, full, hold, hcount, fresh, wanted) or ordinary):
        return 0, 0
    ncell, cx, cy, start, order = cell_list(pos, side, comm_range, FINE)
    m = _rows_within(pos, comm_range * comm_range, ncell, cx, cy, start, order, wanted, indptr,
                     indices)
    if m < 0:
        return -1, 0
    wanted[:] = False
    persist_spread(indptr, indices, live, addressee, full, seen, hops, hold, hcount, fresh,
                   can_hear, hop_limit, best, reached, status)
    moved = 0
    for s in range(status.shape[0]):
        if status[s] != 0:
            moved += 1
    return m, moved


@njit(cache=True)
def persist_senders(live, full, hold, hcount, fresh, wanted):
    """Mark in `wanted` the robots that transmit a persistent message this tick (the messages
    in the rows s with live[s]): every holder when `full`, else the holders that got it last
    tick (the last fresh[s] of hold[s, :hcount[s]]). Whether anyone does."""
    anyone = False
    for s in range(live.shape[0]):
        if not live[s]:
            continue
        lo = 0 if full else hcount[s] - fresh[s]
        for k in range(lo, hcount[s]):
            wanted[hold[s, k]] = True
            anyone = True
    return anyone


@njit(cache=True)
def persist_spread(indptr, indices, live, addressee, full, seen, hops, hold, hcount, fresh,
                   can_hear, hop_limit, best, reached, status):
    """One tick of every persistent message without loss, each in its row s of the radio's
    tables (sim/world/radio.py): the robots that transmit it (every holder when `full`, else
    those that got it last tick) below the hop limit offer it to their neighbours that can hear
    and lack it. Each robot reached gets the hop one more than the lowest-hop holder that reached
    it (so the order the holders offer in does not matter), and joins the row's holders, in id
    order: they are its next tick's fresh holders. status[s]: 1 its addressee now holds it, 2 a
    broadcast reached someone, else 0 (and 0 for the rows not live). `best` (all -1, and left
    so) and `reached` (N,) are scratch the caller keeps."""
    for s in range(live.shape[0]):
        status[s] = 0
        if not live[s] or (not full and fresh[s] == 0):  # nobody new to offer it this tick
            continue
        count = 0
        for k in range(0 if full else hcount[s] - fresh[s], hcount[s]):
            i = hold[s, k]
            h = hops[s, i]
            if not can_hear[i] or h >= hop_limit:
                continue
            for e in range(indptr[i], indptr[i + 1]):
                j = indices[e]
                if seen[s, j] or not can_hear[j]:
                    continue
                if best[j] < 0:
                    reached[count] = j
                    count += 1
                    best[j] = h + 1
                elif h + 1 < best[j]:
                    best[j] = h + 1
        got = reached[:count]
        got.sort()
        n_held = hcount[s]
        for k in range(count):
            j = got[k]
            seen[s, j] = True
            hops[s, j] = best[j]
            best[j] = -1
            hold[s, n_held + k] = j
        hcount[s] = n_held + count
        fresh[s] = count
        a = addressee[s]
        if a >= 0:
            if seen[s, a]:
                status[s] = 1
        elif count:
            status[s] = 2


NEAR_RINGS = 2  # rings of blocks nearest_free_block searches around the point's own block


@njit(cache=True, aot=(
    "(f8, f8, i8, b1[::1], f8[::1], f8[::1], i8[::1], i8[::1], i8[::1], f8[::1], f8[::1], "
    "f8[::1], f8[::1], i8, f8) -> i8"))
def nearest_free_block(x, y, exclude, free, cx, cy, by_block, block_start, block_free, bxmin,
                       bxmax, bymin, bymax, side_blocks, width):
    """The free cell nearest (x, y) other than `exclude` (ties: lowest id), or -1, through
    blocks of cells (sim/cells.py CellTable: `side_blocks` to a side, `width` m wide, block
    (i, j) covering [i, i + 1) x [j, j + 1) widths). First ring by ring around the point's own
    block (its block, then the ring of blocks around it, up to NEAR_RINGS), the ring's blocks
    with free cells opened in order of their lower bound on the distance while it is not above
    the best found; the rings stop once the window they have covered holds the point farther
    than the best from its edge (every block left lies beyond it; a margin for rounding keeps
    every cell beyond strictly farther). Where the window is not enough (free cells far away,
    late in a run), the blocks beyond it are walked best-first by their bounds, as all of
    them were before. The answer is the least (squared distance, id) over the free cells,
    whatever order the blocks open in. On a run's own queries, against the walk over every
    block it replaced: 3.1 -> 1.5 us at N = 2,000's 361 blocks, 9.3 -> 1.5 at N = 10,000's
    1,764, 2.2 -> 1.4-1.5 at N = 1,000's 196, 1.4 -> 1.55 at N = 200's 36 (bench/nearest_cell.py
    times it against that walk, `_beyond` with no window, in the same run)."""
    bi0 = min(max(int(x / width), 0), side_blocks - 1)
    bj0 = min(max(int(y / width), 0), side_blocks - 1)
    last = max(bi0, side_blocks - 1 - bi0, bj0, side_blocks - 1 - bj0)
    lb = np.empty(8 * NEAR_RINGS)  # a ring's blocks to open (8 r in ring r): bounds, ids
    ids = np.empty(8 * NEAR_RINGS, np.int64)
    best_d = np.inf
    best_id = -1
    for r in range(last + 1):
        if best_id >= 0 and _past(x, y, bi0, bj0, r, side_blocks, width, best_d):
            return best_id  # the window of rings < r holds the answer
        if r > NEAR_RINGS:  # free cells are far: the blocks beyond the window, best-first
            return _beyond(x, y, exclude, free, cx, cy, by_block, block_start, block_free, bxmin,
                           bxmax, bymin, bymax, side_blocks, bi0, bj0, best_d, best_id)
        # the ring's blocks with free cells (written out here: a helper called per block cost
        # ~65 ns a call in reference counting of the arrays it was handed)
        k = 0
        lo_i, hi_i, lo_j, hi_j = bi0 - r, bi0 + r, bj0 - r, bj0 + r
        for bj in range(max(lo_j, 0), min(hi_j, side_blocks - 1) + 1):
            row = bj * side_blocks
            if bj == lo_j or bj == hi_j:  # the ring's first and last rows: every block
                for bi in range(max(lo_i, 0), min(hi_i, side_blocks - 1) + 1):
                    if block_free[row + bi] > 0:
                        ids[k] = row + bi
                        k += 1
            else:  # the rows between: their first and last block
                if lo_i >= 0 and block_free[row + lo_i] > 0:
                    ids[k] = row + lo_i
                    k += 1
                if hi_i < side_blocks and block_free[row + hi_i] > 0:
                    ids[k] = row + hi_i
                    k += 1
        best_d, best_id = _open(x, y, exclude, free, cx, cy, by_block, block_start, bxmin, bxmax,
                                bymin, bymax, lb, ids, k, best_d, best_id)
    return best_id  # the rings covered the whole grid


@njit(cache=True, inline="always")
def _past(x, y, bi0, bj0, r, side_blocks, width, best_d):
    """Every block of ring r and beyond is farther from (x, y) than best_d (a squared
    distance): the window of rings < r around block (bi0, bj0) holds the point farther than
    that from each of its sides that has blocks beyond it (with a margin for rounding, so that
    every cell out there is strictly farther)."""
    gap = np.inf
    if bi0 - r + 1 > 0:
        gap = min(gap, x - (bi0 - r + 1) * width)
    if bi0 + r < side_blocks:
        gap = min(gap, (bi0 + r) * width - x)
    if bj0 - r + 1 > 0:
        gap = min(gap, y - (bj0 - r + 1) * width)
    if bj0 + r < side_blocks:
        gap = min(gap, (bj0 + r) * width - y)
    return gap > 0.0 and gap * gap > best_d * (1.0 + 1e-9) + 1e-12


@njit(cache=True)
def _beyond(x, y, exclude, free, cx, cy, by_block, block_start, block_free, bxmin, bxmax, bymin,
            bymax, side_blocks, bi0, bj0, best_d, best_id):
    """nearest_free_block past its window of rings: the other blocks with free cells, opened
    in order of their lower bound while it is not above the best (late in a run few blocks
    have any, so the walk runs over those alone)."""
    nb = block_free.shape[0]
    lb = np.empty(nb)
    ids = np.empty(nb, np.int64)
    k = 0
    for bj in range(side_blocks):  # (by row and column, not by dividing each block's id)
        far = abs(bj - bj0) > NEAR_RINGS
        row = bj * side_blocks
        for bi in range(side_blocks):
            if block_free[row + bi] > 0 and (far or abs(bi - bi0) > NEAR_RINGS):
                ids[k] = row + bi
                k += 1
    return _open(x, y, exclude, free, cx, cy, by_block, block_start, bxmin, bxmax, bymin, bymax,
                 lb, ids, k, best_d, best_id)[1]


@njit(cache=True, inline="always")
def _open(x, y, exclude, free, cx, cy, by_block, block_start, bxmin, bxmax, bymin, bymax, lb,
          ids, k, best_d, best_id):
    """Open the k blocks listed in ids[:k] least lower bound first (their bounds into lb) while
    the bound is not above the best, each one's free cells but `exclude` against the best
    (squared distance, id); returns the new best. (A handful listed: a scan for the least, no
    sort.)"""
    for q in range(k):
        b = ids[q]
        dx = max(max(bxmin[b] - x, 0.0), x - bxmax[b])
        dy = max(max(bymin[b] - y, 0.0), y - bymax[b])
        lb[q] = dx * dx + dy * dy
    while k > 0:
        at = 0
        for q in range(1, k):
            if lb[q] < lb[at]:
                at = q
        if lb[at] > best_d:
            break
        b = ids[at]
        k -= 1  # opened: the last one takes its place
        lb[at] = lb[k]
        ids[at] = ids[k]
        for q in range(block_start[b], block_start[b + 1]):
            c = by_block[q]
            if not free[c] or c == exclude:
                continue
            ddx = cx[c] - x
            ddy = cy[c] - y
            d2 = ddx * ddx + ddy * ddy
            if d2 < best_d or (d2 == best_d and c < best_id):
                best_d = d2
                best_id = c
    return best_d, best_id


@njit(cache=True, aot="(f8[:, ::1], f8, f8) -> (i8, f8)")
def nearest_point(xy, x, y):
    """(index, distance) of the point of xy (k, 2) nearest (x, y), the lowest index on a tie,
    (0, inf) when there is none: memory.py `nearest`'s scan, compiled, its distances
    CPython's (exact.hypot; numba's own hypot differs in the last place). Squared distances
    first keep the points within a hair of the nearest (exact.hypot costs ten times the
    square); the exact scan runs over those, in index order."""
    k = xy.shape[0]
    d2 = np.empty(k)
    lo = np.inf
    for i in range(k):
        dx = xy[i, 0] - x
        dy = xy[i, 1] - y
        d2[i] = dx * dx + dy * dy
        if d2[i] < lo:
            lo = d2[i]
    cut = lo * (1 + 1e-9) + 1e-12
    best = 0
    bd = np.inf
    for i in range(k):
        if d2[i] <= cut:
            d = hypot(x - xy[i, 0], y - xy[i, 1])
            if d < bd:
                best = i
                bd = d
    return best, bd


@njit(cache=True, aot=(
    "(b1[::1], i8[::1], i8[::1], i8[::1], f8[:, ::1], f8[:, ::1], f8, f8, f8) -> i8"))
def home_slot(taken, free_in_tile, by_tile, tile_start, xy, centres, x, y, spacing):
    """The home slot a robot at (x, y) takes (sim/cells.py HomeSlots.choose), or -1 if none is
    free: in the home block (tile) nearest (x, y) that has a free slot (ties: lowest tile), the
    first free slot in start order whose column has no taken slot farther from the wall (within
    0.75 spacing across, beyond it in y), else that block's first free slot. by_tile lists the
    slots tile by tile, ascending inside each (tile_start: where each tile's run begins);
    free_in_tile counts each tile's free slots (late in a scaled run the first free slot of a
    block lies deep in it, and finding it in every one of N = 10,000's 484 blocks cost 17 us)."""
    ntile = centres.shape[0]
    best = -1
    bd = np.inf
    for j in range(ntile):
        if free_in_tile[j] > 0:
            d = np.hypot(centres[j, 0] - x, centres[j, 1] - y)
            if best < 0 or d < bd:
                best = j
                bd = d
    if best < 0:
        return -1
    across = 0.75 * spacing
    first = -1
    for q in range(tile_start[best], tile_start[best + 1]):
        s = by_tile[q]
        if taken[s]:
            continue
        if first < 0:
            first = s
        sx = xy[s, 0]
        sy = xy[s, 1]
        clear = True
        for r in range(tile_start[best], tile_start[best + 1]):
            u = by_tile[r]
            if taken[u] and abs(xy[u, 0] - sx) < across and xy[u, 1] > sy:
                clear = False
                break
        if clear:
            return s
    return first
