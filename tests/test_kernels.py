"""The compiled kernels against plain-Python references on random layouts."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit

from swarmlog.sim.kernels import motion as kernels
from swarmlog.sim.kernels import search
from swarmlog.sim.kernels.exact import hypot
from swarmlog.sim.kernels.grid import cell_list, pair_grid, pairs_in


def close_pairs(pos, side, cut):
    """The pairs within `cut`, over a grid of their own (steering keeps one for the run)."""
    return pairs_in(pos, side, cut, pair_grid(len(pos), side, cut))


def ref_proximity(pos, theta, r, rng, side, n_s, front_half):
    step = 2 * math.pi / n_s
    hits = [set() for _ in pos]

    def sensor(b):
        return min(int(((b + math.pi) % (2 * math.pi)) // step), n_s - 1)
    for i in range(len(pos)):
        for j in range(len(pos)):
            if i != j and math.dist(pos[i], pos[j]) <= 2 * r + rng:
                b = math.atan2(pos[j][1] - pos[i][1], pos[j][0] - pos[i][0])
                hits[i].add(sensor(b - theta[i]))
        x, y = pos[i]
        for cond, bearing in ((x < r + rng, math.pi), (x > side - r - rng, 0.0),
                              (y < r + rng, -math.pi / 2), (y > side - r - rng, math.pi / 2)):
            if cond:
                hits[i].add(sensor(bearing - theta[i]))
    ang = [-math.pi + (k + 0.5) * step for k in range(n_s)]
    coll = np.array([bool(h) for h in hits])
    front = np.array([any(abs(ang[k]) < front_half for k in h) for h in hits])
    asum = np.array([sum(ang[k] for k in sorted(h)) for h in hits])
    # the heading away from the summed obstacle vector (for a robot that senses nothing: the
    # zero vector's, theta + atan2(-0.0, -0.0))
    sx = [sum((math.cos(ang[k]) for k in sorted(h)), 0.0) for h in hits]  # the kernel's order
    sy = [sum((math.sin(ang[k]) for k in sorted(h)), 0.0) for h in hits]
    away = np.array([t + math.atan2(-a, -b) for t, a, b in zip(theta, sy, sx, strict=True)])
    return coll, front, asum, away


@pytest.mark.parametrize("n, side, seed", [(2, 1.0, 0), (20, 3.0, 1), (200, 8.0, 2), (60, 15.0, 3)])
def test_proximity_matches_the_reference(n, side, seed):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0, side, (n, 2))
    theta = rng.uniform(-math.pi, math.pi, n)
    got = kernels.proximity(pos, theta, 0.085, 0.10, side, 24, math.pi / 3,
                            *close_pairs(pos, side, 2 * 0.085 + 0.10))
    want = ref_proximity(pos.tolist(), theta.tolist(), 0.085, 0.10, side, 24, math.pi / 3)
    assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
    np.testing.assert_allclose(got[2], want[2], atol=1e-12)
    blind = ~want[0]  # robots that sense nothing: the same double, to the bit
    assert blind.any() and np.array_equal(got[3][blind], want[3][blind])
    np.testing.assert_allclose(got[3][~blind], want[3][~blind], atol=1e-9)


@pytest.mark.parametrize("n, side, cut", [(1, 15.0, 0.6), (20, 15.0, 0.6), (400, 105.0, 0.6),
                                          (300, 2.0, 0.6), (50, 1.0, 3.0)])
def test_close_pairs_are_every_pair_within_the_cut_by_first_id(n, side, cut):
    # half the swarm crowds a corner (a dock's queue); (300, 2.0): more pairs than the first
    # buffer holds; (50, 1.0, 3.0): one cell for the whole arena
    rng = np.random.default_rng(n)
    pos = rng.uniform(0, side, (n, 2))
    pos[: n // 2] = rng.uniform(0, min(side, 1.5), (n // 2, 2))
    pos[n // 2 :: 7, 0] = 0.0  # robots on a cell boundary and the arena's edge
    first, second = close_pairs(pos, side, cut)
    want = sorted((i, j) for i in range(n) for j in range(i + 1, n)
                  if (pos[j, 0] - pos[i, 0]) ** 2 + (pos[j, 1] - pos[i, 1]) ** 2 <= cut * cut)
    got = list(zip(first.tolist(), second.tolist(), strict=True))
    assert sorted(got) == want and first.tolist() == sorted(first.tolist())
    assert n < 300 or len(got) > 8 * n + 16


def test_the_pair_grid_is_left_clear_and_never_finer_than_the_cut():
    rng = np.random.default_rng(5)
    pos = rng.uniform(0, 15.0, (200, 2))
    head = pair_grid(200, 15.0, 0.6)
    nc = head.shape[0]
    assert 15.0 / nc >= 0.6 and nc > 9  # finer than the old cells of one robot each (9 a side)
    assert (head == -1).all() and head.shape == (nc, nc)
    for _ in range(2):  # a second search over the same grid finds the same pairs
        a, b = pairs_in(pos, 15.0, 0.6, head)
        assert (head == -1).all()
    assert np.array_equal(np.stack(close_pairs(pos, 15.0, 0.6)), np.stack((a, b)))
    with pytest.raises(ValueError, match="smaller than the cut"):
        pairs_in(pos, 15.0, 0.6, np.full((nc + 2, nc + 2), -1, np.int32))


@pytest.mark.parametrize("n, side, r", [(1, 15.0, 3.0), (30, 15.0, 3.0), (500, 60.0, 3.0), (40, 10.0, 30.0),
                                        (300, 1.0, 3.0)])  # the last: more than the first buffer holds
def test_radio_rows_match_brute_force(n, side, r):
    rng = np.random.default_rng(n)
    pos = rng.uniform(0, side, (n, 2))
    for wanted in (np.ones(n, bool), rng.random(n) < 0.2):
        indptr, idx = search.radio_rows(pos, r, side, wanted)
        for i in range(n):
            want = [j for j in range(n) if j != i and math.dist(pos[i], pos[j]) <= r] if wanted[i] else []
            assert idx[indptr[i]:indptr[i + 1]].tolist() == want


def _scan(points, p):
    """The plain scan the FSM's nearest() must equal: first strictly nearer point wins."""
    best, bd = 0, math.inf
    for i, q in enumerate(points):
        d = math.hypot(p[0] - q[0], p[1] - q[1])
        if d < bd:
            best, bd = i, d
    return best, bd


@njit
def _hypots(x, y):
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        out[i] = hypot(x[i], y[i])
    return out


@pytest.mark.parametrize("scale", [1e-300, 1e-6, 1.0, 15.0, 400.0, 1e300])
def test_compiled_hypot_is_cpythons_to_the_bit(scale):
    # numba's math.hypot (the C library's) differs from CPython's in the last place on ~0.6% of
    # pairs: this one must differ on none, at any magnitude, one coordinate much the smaller too
    rng = np.random.default_rng(int(-math.log10(scale) * 10) % 2**16)
    x = rng.uniform(-scale, scale, 100_000)
    y = rng.uniform(-scale, scale, 100_000)
    y[::4] *= 1e-9
    y[1::4] = 0.0
    want = np.array([math.hypot(a, b) for a, b in zip(x.tolist(), y.tolist(), strict=True)])
    assert np.array_equal(_hypots(x, y), want)
    for a, b in [(0.0, 0.0), (-0.0, 5.0), (3.0, -4.0), (math.inf, math.nan), (1.0, -math.inf),
                 (5e-324, 1e-310)]:
        assert hypot(a, b) == math.hypot(a, b)
    assert math.isnan(hypot(math.nan, 1.0))


@settings(max_examples=300, deadline=None)
@given(k=st.integers(1, 200), seed=st.integers(0, 2**16), grid=st.booleans())
def test_nearest_station_equals_the_plain_scan_ties_included(k, seed, grid):
    # a plain tuple is scanned in Python up to memory._MANY points, a Points compiled from two
    from swarmlog.sim.controllers.thesis.memory import Points, nearest
    rng = np.random.default_rng(seed)
    if grid:  # tiled stations: exact ties between tiles are common
        pts = tuple((15.0 * (i % 7) + 8.5, 15.0 * (i // 7) + 0.5) for i in range(k))
        queries = [(15.0 * rng.integers(0, 7) + 16.0, 15.0 * rng.integers(0, 7) + 0.5)
                   for _ in range(20)]
    else:
        pts = tuple(map(tuple, rng.uniform(0, 100, (k, 2)).tolist()))
        queries = [tuple(q) for q in rng.uniform(-5, 105, (20, 2)).tolist()]
    fixed = Points(pts)
    for q in queries:
        assert nearest(pts, q) == nearest(fixed, q) == _scan(pts, q)


def test_nearest_keeps_no_array_per_throwaway_tuple():
    # a fresh tuple of stations per call must not pile up arrays (it did: 6.5 GB at N=10,000).
    # What is kept is what grows with the calls: numpy's own caches fill in the first window
    # (numpy 2.4 keeps ~100 kB on its first conversions), a leak keeps growing in the second.
    import gc
    import tracemalloc

    from swarmlog.sim.controllers.thesis import memory

    def window(k0: int) -> None:
        for k in range(k0, k0 + 500):
            memory.nearest(tuple((float(i + k), 0.0) for i in range(20)), (0.0, 0.0))
        gc.collect()
    tracemalloc.start()
    window(0)
    first = tracemalloc.get_traced_memory()[0]
    window(500)
    kept = tracemalloc.get_traced_memory()[0] - first
    tracemalloc.stop()
    assert kept < 20_000  # 500 more arrays of 20 points kept would be 160 kB and more
    pts = memory.Points(((1.0, 2.0),) * 20)
    assert pts.xy is pts.xy and memory.nearest(pts, (0.0, 0.0)) == memory.nearest(tuple(pts), (0.0, 0.0))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 40), st.integers(0, 40)), min_size=4, max_size=30),
       st.lists(st.tuples(st.floats(-3, 43), st.floats(-3, 43)), min_size=1, max_size=50))
def test_a_cells_nearest_station_candidates_give_the_full_scans_answer(stations, probes):
    # stations on a half-metre lattice make ties and cell-edge cases common
    from swarmlog.sim.controllers.thesis.memory import Points, dist, nearest
    pts = Points((x / 2, y / 2) for x, y in stations)
    for p in probes + [(x / 2, y / 2) for x, y in stations[:5]]:
        want = min(range(len(pts)), key=lambda i: (dist(p, pts[i]), i))
        assert nearest(pts, p) == (want, dist(p, pts[want]))




@njit
def ref_field_headings(pos, goal, has_goal, radius, field_range, side, k_rep, k_tan):
    """The field as the recorded runs computed it: the pair sums in the order of a walk over
    a cell list of one cell per robot (block row by row, then id), compiled as the kernel is
    (the same hypot and atan2 to the bit)."""
    n = pos.shape[0]
    fx, fy, rep = np.zeros(n), np.zeros(n), np.zeros(n)
    contact = 2 * radius
    span = max(field_range - contact, 1e-9)
    ncell, cx, cy, counts, order = cell_list(pos, side, field_range)
    for i in range(n):
        for b in range(cy[i] - 1, cy[i] + 2):  # the 3x3 block, row by row
            for a in range(cx[i] - 1, cx[i] + 2):
                if not (0 <= a < ncell and 0 <= b < ncell):
                    continue
                c = b * ncell + a
                for k in range(counts[c], counts[c + 1]):
                    j = order[k]
                    if j <= i:
                        continue
                    dx, dy = pos[i, 0] - pos[j, 0], pos[i, 1] - pos[j, 1]
                    d = math.hypot(dx, dy)
                    if d >= field_range or d == 0.0:
                        continue
                    s = k_rep * min(1.0, (field_range - d) / span)
                    ux, uy = dx / d, dy / d
                    fx[i] += s * (ux - k_tan * uy)
                    fy[i] += s * (uy + k_tan * ux)
                    fx[j] += s * (-ux + k_tan * uy)
                    fy[j] += s * (-uy - k_tan * ux)
                    rep[i] += s
                    rep[j] += s
    heading = np.zeros(n)
    wall = radius + kernels.WALL_RADIUS
    for i in range(n):
        x, y = pos[i, 0], pos[i, 1]
        for dist_w, wx, wy in ((x - wall, 1.0, 0.0), (side - wall - x, -1.0, 0.0),
                               (y - wall, 0.0, 1.0), (side - wall - y, 0.0, -1.0)):
            if dist_w < field_range - contact:
                s = k_rep * (field_range - contact - dist_w) / span
                fx[i] += s * wx
                fy[i] += s * wy
        if has_goal[i]:
            gx, gy = goal[i, 0] - x, goal[i, 1] - y
            g = math.hypot(gx, gy)
            if g > 0.0:
                fx[i] += gx / g
                fy[i] += gy / g
        heading[i] = math.atan2(fy[i], fx[i])
    return heading, rep


def _field(pos, goal, has_goal, radius, field_range, side, k_rep, k_tan):
    """The field with its pairs searched at its own cut (as steering does with the field alone)."""
    return kernels.field_headings(pos, goal, has_goal, radius, field_range, side, k_rep, k_tan,
                                  *close_pairs(pos, side, field_range * kernels.FIELD_CUT))


@pytest.mark.parametrize("n, side, seed", [(2, 1.0, 0), (40, 3.0, 1), (300, 30.0, 2), (250, 9.0, 3)])
def test_field_sums_are_bit_identical_to_the_walk_over_one_cell_per_robot(n, side, seed):
    # the pairs come from a finer cell list, then are put back in the coarse walk's order:
    # floating-point sums depend on that order, so the headings must match to the bit; half
    # the robots crowd one corner (many robots per coarse cell, as at a sink or a dock)
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0, side, (n, 2))
    pos[: n // 2] = rng.uniform(0, min(side, 2.0), (n // 2, 2))
    goal = rng.uniform(0, side, (n, 2))
    has_goal = rng.random(n) < 0.7
    args = (pos, goal, has_goal, 0.085, 0.6, side, 1.5, 0.5)
    heading, rep, dgoal = _field(*args)
    want_heading, want_rep = ref_field_headings(*args)
    assert np.array_equal(rep, want_rep) and np.array_equal(heading, want_heading)
    # the distances to goal control reads instead of its own hypot: its doubles, 0 without a goal
    want_d = np.hypot(goal[:, 0] - pos[:, 0], goal[:, 1] - pos[:, 1]) * has_goal
    assert np.array_equal(dgoal, want_d) and dgoal[has_goal].all()
    shuffled = _field(pos[::-1].copy(), goal[::-1].copy(), has_goal[::-1].copy(),
                                      *args[3:])[1][::-1]
    assert not np.array_equal(shuffled, rep) or n < 40  # the order does change the bits


@pytest.mark.parametrize("n, side, seed, field_range", [(40, 3.0, 1, 0.6), (300, 30.0, 2, 0.6),
                                                        (250, 9.0, 3, 0.15)])
def test_steering_shares_one_neighbour_search_to_the_bit(n, side, seed, field_range):
    # steer finds the pairs once, at the wider of the field's and the sensors' cuts, and both
    # read them: the same hits and the same field sums as each searching at its own cut (the
    # last case: a field narrower than the sensors' reach)
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0, side, (n, 2))
    pos[: n // 2] = rng.uniform(0, min(side, 2.0), (n // 2, 2))
    theta = rng.uniform(-math.pi, math.pi, n)
    goal, has_goal = rng.uniform(0, side, (n, 2)), rng.random(n) < 0.7
    cut = max(field_range * kernels.FIELD_CUT, 2 * 0.085 + 0.10)
    ci, cj = close_pairs(pos, side, cut)
    shared = kernels.proximity(pos, theta, 0.085, 0.10, side, 24, math.pi / 3, ci, cj)
    alone = kernels.proximity(pos, theta, 0.085, 0.10, side, 24, math.pi / 3,
                              *close_pairs(pos, side, 2 * 0.085 + 0.10))
    assert all(np.array_equal(a, b) for a, b in zip(shared, alone, strict=True)) and alone[0].any()
    field = (pos, goal, has_goal, 0.085, field_range, side, 1.5, 0.5)
    got, want = kernels.field_headings(*field, ci, cj), _field(*field)
    assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1]) and want[1].any()


def test_a_kernels_direct_code_is_its_compiled_code_for_those_types():
    """numba_setup.direct: the code the engine binds at a kernel's first call computes what
    the kernel computes, for the types it was bound for, and other types get their own."""
    from swarmlog.numba_setup import bind, direct
    from swarmlog.sim.kernels import lanes as ln
    from swarmlog.sim.kernels import ledger
    rng = np.random.default_rng(3)
    n = 9
    state, battery = rng.integers(0, 4, n), rng.random(n) * 50

    def logged():  # tally's outputs, made by its caller
        return np.empty(n, np.float32), np.empty(n, np.uint16), np.empty(n, np.uint8)

    def lanes(buffer_n, parked, alive):  # tally's inputs, as rows of the lanes' blocks
        rows = ln.Lanes(n, {k: np.zeros(4, bool) for k in ln.MASKS})
        rows.i[ln.Z_STATE], rows.f[ln.F_BATTERY], rows.i[ln.Z_BUFFER_N] = state, battery, buffer_n
        rows.b[ln.B_PARKED], rows.b[ln.B_ALIVE] = parked, alive
        return rows.blocks[:3]
    buffer_n, parked, alive = rng.integers(0, 3, n), rng.random(n) < 0.5, rng.random(n) < 0.8
    ticks, blocks = np.zeros((n, 4), np.int64), lanes(buffer_n, parked, alive)
    fast = direct(ledger.tally, (ticks, *blocks, *logged()))
    ref_ticks = ticks.copy()
    got, want = logged(), logged()
    got_settled, want_settled = fast(ticks, *blocks, *got), ledger.tally(ref_ticks, *blocks, *want)
    for g, w, v in zip(got, want, (battery, buffer_n, state), strict=True):
        assert np.array_equal(g, w) and np.array_equal(g, v.astype(g.dtype))
    assert got_settled is want_settled and np.array_equal(ticks, ref_ticks)
    assert ticks.sum() == n
    settled = lanes(np.zeros(n, np.int64), np.ones(n, bool), alive)
    assert fast(np.zeros((n, 4), np.int64), *settled, *logged()) is True
    assert fast(ticks, *blocks, *logged()) is bool(buffer_n.sum() == 0 and np.all(parked[alive]))
    # a kernel bound for float64 positions is not the one for float32 ones
    p64 = rng.random((n, 2)) * 15
    th = rng.random(n)
    out = (np.empty((n, 2)), np.empty(n), np.empty((3, n), np.float32))
    code64 = direct(ledger.poses, (p64, th, *out))
    code32 = direct(ledger.poses, (p64.astype(np.float32), th, *out))
    assert code64 is not code32
    code64(p64, th, *out)
    got = out[2].copy()
    ledger.poses(p64, th, *out)
    assert np.array_equal(got, out[2]) and np.array_equal(got[0], p64[:, 0].astype(np.float32))

    class Caller:
        _k = None
    c = Caller()
    assert bind(c, "_k", ledger.poses, (p64, th, *out)) is c._k is code64  # kept for later calls


@pytest.mark.parametrize("overrides", [
    [],  # the thesis default: the radio's exact step, the settled flag at the end
    ["chargers.count=2", 'faults=[{robot=2, kind="mute", start=5.0}]'],
    ["comm.persist=false", 'nav.mode="alg2"'],
])
def test_the_engines_bound_kernels_compute_what_the_dispatcher_does(overrides, monkeypatch):
    """The engine calls its per-tick kernels through the code bound at their first call
    (numba_setup.bind), which reads later calls' arguments as the first call's types,
    unchecked. Every tick's output must be what the same run gives through numba's
    dispatcher, which checks them: a call site whose types drift fails here."""
    from helpers import run_digests

    from swarmlog import numba_setup
    bound = run_digests(overrides, seed=1, max_ticks=1500)
    monkeypatch.setattr(numba_setup, "direct", lambda kernel, args: kernel)  # the dispatcher
    assert run_digests(overrides, seed=1, max_ticks=1500) == bound
