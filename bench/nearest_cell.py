"""The nearest free cell (the dispatcher's query at every decision that picks a cell), on a run's
own queries: the ring search against the best-first walk over every block it replaced, both
timed in this run on the same table and queries.

Usage: python bench/nearest_cell.py [--sizes 200,1000,2000,10000] [--ticks 100]

For each N the scaled world runs --ticks ticks (bench/sim_speed.py's window setup), keeping every
`CellTable.nearest` query it asks; the last 300 are then asked again of the table as the run left
it, through `search.nearest_free_block` (rings around the point's own block, then the blocks
beyond) and through the whole-grid walk (`search._beyond` with no window), after checking that
the two give the same cell for every query. Printed: blocks, queries a tick, us per query each
way (the kernel's call, its dispatch included), and their ratio.
"""

from __future__ import annotations

import argparse
import time

from sim_speed import warm, window_sim

from swarmlog.sim.kernels import search
from swarmlog.sim.world.cells import CellTable


def _queries(n: int, ticks: int):
    sim = window_sim(n)
    asked, nearest = [], CellTable.nearest

    def kept(self, x, y, exclude=-1):
        asked.append((float(x), float(y), int(exclude)))
        return nearest(self, x, y, exclude)

    CellTable.nearest = kept
    try:
        for _ in range(ticks):
            sim.step()
    finally:
        CellTable.nearest = nearest
    return sim.cells, asked


def _time(f, queries, repeats: int = 7) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for q in queries:
            f(*q)
        best = min(best, time.perf_counter() - t0)
    return best / len(queries) * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="200,1000,2000,10000")
    ap.add_argument("--ticks", type=int, default=100)
    args = ap.parse_args()
    warm()
    print(f"{'N':>6} {'blocks':>7} {'queries/tick':>13} {'rings us':>9} {'whole-grid us':>14} {'ratio':>6}")
    for n in (int(s) for s in args.sizes.split(",")):
        c, asked = _queries(n, args.ticks)
        a, b = _compare(n, c, asked[-300:])
        print(f"{n:>6} {len(c.block_free):>7} {len(asked) / args.ticks:>13.1f} {a:>9.2f} {b:>14.2f} "
              f"{b / a:>6.2f}")


def _compare(n: int, c: CellTable, queries) -> tuple[float, float]:
    """us per query through the ring search and through the whole-grid walk (checked equal)."""
    tables = (c.free, c.cx, c.cy, c.by_block, c.block_start, c.block_free, c.bxmin, c.bxmax,
              c.bymin, c.bymax)

    def rings(x, y, e):
        return search.nearest_free_block(x, y, e, *tables, c.side_blocks, c.block_width)

    def whole(x, y, e):  # no window to skip: every block with free cells, best-first
        return search._beyond(x, y, e, *tables, c.side_blocks, -10**9, -10**9, float("inf"), -1)

    if any(rings(*q) != whole(*q) for q in queries):
        raise SystemExit(f"N = {n}: the two searches disagree")
    return _time(rings, queries), _time(whole, queries)

if __name__ == "__main__":
    main()
