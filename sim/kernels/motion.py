"""Compiled per-tick kernels (numba): the loops over robots that run every tick.

Proximity sensing and the potential field through a grid of cells (O(N)), wheel control
(the three in one call: `steer`), the wake scan (arrival, battery check, timers, partners),
the followers' targets and the stuck detector. What a tick records (poses, odometry and
battery drain, the state tally) is kernels/ledger.py; the searches (radio neighbourhoods,
nearest free cell, nearest station) kernels/search.py, over the same cell list. At swarm sizes
of tens of robots a tick is a few dozen microseconds of real work, and numpy's per-call
overhead (about a microsecond a call, dozens of calls) dominated it; one compiled pass over the
robots removes that overhead at every size. Tests compare them with plain-Python references
(tests/test_kernels.py).
"""

from __future__ import annotations

import math

import numpy as np

from swarmlog.numba_setup import njit
from swarmlog.sim.kernels import lanes as ln
from swarmlog.sim.kernels.grid import grid_side, pair_grid, pairs_in

WALL_RADIUS = 0.01  # m: the walls' half thickness (physics' segments, the field's repulsion)
FULL = 1e-9  # energy units: a battery this close to its capacity is full (never low)
# a robot bound for a sink or dock (or a meeting point) is served at the edge of its crowd:
# within CROWD_NEAR x the station's area radius, or CROWD_FAR x with its way ahead blocked
CROWD_NEAR, CROWD_FAR = 2, 3


@njit(cache=True)
def _sensor_index(bearing: float, step: float, n_sensors: int) -> int:
    rel = (bearing + math.pi) % (2 * math.pi)
    k = int(rel // step)
    return n_sensors - 1 if k > n_sensors - 1 else k


@njit(cache=True)
def proximity(pos, theta, radius, sensor_range, side, n_sensors, front_half_angle, first,
              second):
    """Sensor hits of every robot: (in_collision, front, angle_sum, away), thesis Alg. 2.

    A sensor reads > 0 when another robot's body or a wall is within `sensor_range` of the
    body's edge in its sector. The robot pairs are candidates i < j (first, second) from
    grid.pairs_in at a cut no smaller than the reach (2 radius + range); those within reach
    (its own squared-distance test) are seen, and a hit is a hit in whatever order they come.
    """
    n = pos.shape[0]
    step = 2 * math.pi / n_sensors
    hit = np.zeros((n, n_sensors), dtype=np.bool_)
    seen = np.zeros(n, dtype=np.bool_)  # any sensor of the robot reads (most see nothing)
    reach = 2 * radius + sensor_range
    r2 = reach * reach
    for p in range(first.shape[0]):
        i, j = first[p], second[p]
        dx = pos[j, 0] - pos[i, 0]
        dy = pos[j, 1] - pos[i, 1]
        if dx * dx + dy * dy > r2:
            continue
        bij = math.atan2(dy, dx)
        hit[i, _sensor_index(bij - theta[i], step, n_sensors)] = True
        hit[j, _sensor_index(bij + math.pi - theta[j], step, n_sensors)] = True
        seen[i] = seen[j] = True
    lim = radius + sensor_range
    for i in range(n):
        x = pos[i, 0]
        y = pos[i, 1]
        if x < lim:
            hit[i, _sensor_index(math.pi - theta[i], step, n_sensors)] = seen[i] = True
        if x > side - lim:
            hit[i, _sensor_index(0.0 - theta[i], step, n_sensors)] = seen[i] = True
        if y < lim:
            hit[i, _sensor_index(-math.pi / 2 - theta[i], step, n_sensors)] = seen[i] = True
        if y > side - lim:
            hit[i, _sensor_index(math.pi / 2 - theta[i], step, n_sensors)] = seen[i] = True
    in_collision = np.zeros(n, np.bool_)
    front = np.zeros(n, np.bool_)
    angle_sum = np.zeros(n)
    away = np.zeros(n)
    for i in range(n):
        sx = 0.0
        sy = 0.0
        for k in range(n_sensors if seen[i] else 0):
            if hit[i, k]:
                ang = -math.pi + (k + 0.5) * step
                in_collision[i] = True
                if abs(ang) < front_half_angle:
                    front[i] = True
                angle_sum[i] += ang
                sx += math.cos(ang)
                sy += math.sin(ang)
        # (nothing seen: atan2(-0.0, -0.0) is -pi exactly, so the same double without the call)
        away[i] = theta[i] + math.atan2(-sy, -sx) if seen[i] else theta[i] - math.pi
    return in_collision, front, angle_sum, away


@njit(cache=True, aot=(
    "(f8[:, :], f8[:, ::1], f8[:, ::1], b1[:, ::1], i8[:, ::1], b1[:, ::1], i8, f8, f8, f8, "
    "f8, f8, b1) -> i8"))
def wake_scan(pos, goal, F, B, Z, M, t, lam, margin, reserve, capacity, transfer_range,
              wake_parked):
    """Who must decide this tick: arrival, battery check (Alg. 6), timers, a gatherer whose
    relayer has come within `transfer_range` (`want_partner`), and the parked robots when
    `wake_parked`. A full battery is never low: it cannot do better (the robot goes anyway).
    Fills `arrived`, `low` and `partner_d` (the partner's distance, inf where no partner is
    awaited), and the woken ids, ascending, into woken[:k]; returns k (no array handed back:
    ledger.poses says why). The dead never wake. The arrays are the lanes' rows
    (kernels/lanes.py: F, B, Z and the states' flags M)."""
    has_goal, alive, parked = B[ln.B_HAS_GOAL], B[ln.B_ALIVE], B[ln.B_PARKED]
    want_partner, arrived, low = B[ln.B_WANT_PARTNER], B[ln.B_ARRIVED], B[ln.B_LOW]
    reach, tail, battery = F[ln.F_REACH], F[ln.F_TAIL], F[ln.F_BATTERY]
    partner_d = F[ln.F_PARTNER_D]
    state, wake_at, partner, woken = Z[ln.Z_STATE], Z[ln.Z_WAKE_AT], Z[ln.Z_PARTNER], Z[ln.Z_WOKEN]
    checked, decides = M[ln.M_CHECKED], M[ln.M_DECIDES]
    n = pos.shape[0]
    k = 0
    arrived[:] = False
    low[:] = False
    partner_d[:] = np.inf
    for i in range(n):
        if want_partner[i]:
            q = partner[i]
            partner_d[i] = math.hypot(pos[q, 0] - pos[i, 0], pos[q, 1] - pos[i, 1])
        if not alive[i]:
            continue
        d = math.hypot(goal[i, 0] - pos[i, 0], goal[i, 1] - pos[i, 1])
        if has_goal[i]:
            if d < reach[i]:
                arrived[i] = True
            if (checked[state[i]] and battery[i] < lam * (d + tail[i]) * (1.0 + margin) + reserve
                    and battery[i] < capacity - FULL):
                low[i] = True
        if (decides[state[i]] or (wake_at[i] >= 0 and wake_at[i] <= t)
                or arrived[i] or low[i] or partner_d[i] <= transfer_range
                or (wake_parked and parked[i])):
            woken[k] = i
            k += 1
    return k


@njit(cache=True, aot=(
    "(f8[:, :], i8[::1], b1[::1], f8[:, ::1], b1[::1], f8[::1], f8[:, ::1], f8[::1], f8, "
    "f8) -> none"))
def follow_targets(pos, follow, has_goal, mem_goal, mem_has_goal, mem_reach, goal, reach,
                   follow_radius, follow_reach):
    """A follower within `follow_radius` of its partner steers at it (reach `follow_reach`);
    farther away, at its own goal (`mem_*`, from its memory)."""
    for i in range(pos.shape[0]):
        j = follow[i]
        if j < 0:
            continue
        if math.hypot(pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1]) < follow_radius:
            goal[i, 0] = pos[j, 0]
            goal[i, 1] = pos[j, 1]
            reach[i] = follow_reach
            has_goal[i] = True
        elif mem_has_goal[i]:
            goal[i, 0] = mem_goal[i, 0]
            goal[i, 1] = mem_goal[i, 1]
            reach[i] = mem_reach[i]
        else:
            has_goal[i] = False


FIELD_CUT = 1.0 + 1e-9  # x field_range: the candidates' cut, a hair wide of the exact test
# (hypot < field_range), so rounding in the squared distance leaves no pair out


@njit(cache=True)
def _field_pairs(pos, side, field_range, cand_i, cand_j):
    """The pairs the field sums over: for each robot i, the robots j > i within field_range
    (0 < d), as CSR (first, pairs), in the order of the block walk over a cell list of one
    cell per robot (by the neighbour's cell in the 3x3 block row by row, then by id). The
    field's sums are floating point, so this order is part of what a run computes; the pairs
    themselves come from grid.pairs_in (its fine cells: in a crowd a cell per robot holds
    many robots beyond the range) and are then put in that order."""
    n = pos.shape[0]
    coarse = grid_side(n, side, field_range, 1.0)
    size = side / coarse
    gx = np.empty(n, np.int64)
    gy = np.empty(n, np.int64)
    for i in range(n):  # each robot's cell in the one-cell-per-robot list
        gx[i] = min(max(int(pos[i, 0] / size), 0), coarse - 1)
        gy[i] = min(max(int(pos[i, 1] / size), 0), coarse - 1)
    first = np.zeros(n + 1, np.int64)
    pairs = np.empty(cand_i.shape[0], np.int64)
    keys = np.empty(cand_i.shape[0], np.int64)
    m = 0
    p = 0
    for i in range(n):
        lo = m
        while p < cand_i.shape[0] and cand_i[p] == i:  # the candidates come by i ascending
            j = cand_j[p]
            p += 1
            d = math.hypot(pos[i, 0] - pos[j, 0], pos[i, 1] - pos[j, 1])
            if d >= field_range or d == 0.0:
                continue
            # the coarse walk's order: block row, block column, id
            keys[m] = ((gy[j] - gy[i] + 1) * 3 + (gx[j] - gx[i] + 1)) * n + j
            pairs[m] = j
            m += 1
        for a in range(lo + 1, m):  # a robot's few neighbours: insertion sort by key
            kv, pv = keys[a], pairs[a]
            b = a - 1
            while b >= lo and keys[b] > kv:
                keys[b + 1] = keys[b]
                pairs[b + 1] = pairs[b]
                b -= 1
            keys[b + 1] = kv
            pairs[b + 1] = pv
        first[i + 1] = m
    return first, pairs[:m]


@njit(cache=True)
def field_headings(pos, goal, has_goal, radius, field_range, side, k_rep, k_tan, cand_i, cand_j):
    """Nav mode `field`: the heading of each robot's potential field. The goal attracts with
    unit strength; every robot within `field_range` (centre to centre) repels, from 0 at the
    edge of the range to `k_rep` at contact, with a tangential share `k_tan` that turns it to
    pass on the right (both robots of a head-on pair veer to their right); walls repel within
    the same range. The robot pairs are candidates i < j (cand_i, cand_j) from grid.pairs_in
    at a cut no smaller than field_range x FIELD_CUT (_field_pairs keeps those in range, in
    the walk's order). Returns (headings, strength of the repulsion, distance to goal: 0
    without one), each (N,): control reads the last rather than compute it again."""
    n = pos.shape[0]
    fx = np.zeros(n)
    fy = np.zeros(n)
    rep = np.zeros(n)
    contact = 2 * radius
    span = max(field_range - contact, 1e-9)
    if n > 1:
        first, pairs = _field_pairs(pos, side, field_range, cand_i, cand_j)
        for i in range(n):
            for k in range(first[i], first[i + 1]):
                j = pairs[k]
                dx = pos[i, 0] - pos[j, 0]
                dy = pos[i, 1] - pos[j, 1]
                d = math.hypot(dx, dy)
                s = k_rep * min(1.0, (field_range - d) / span)
                ux, uy = dx / d, dy / d  # from j to i
                # i is pushed along u and turned to its right (-uy, ux); j the mirror image
                fx[i] += s * (ux - k_tan * uy)
                fy[i] += s * (uy + k_tan * ux)
                fx[j] += s * (-ux + k_tan * uy)
                fy[j] += s * (-uy - k_tan * ux)
                rep[i] += s
                rep[j] += s
    heading = np.zeros(n)
    dgoal = np.zeros(n)
    wall = radius + WALL_RADIUS
    for i in range(n):
        x, y = pos[i, 0], pos[i, 1]
        for dist_w, wx, wy in ((x - wall, 1.0, 0.0), (side - wall - x, -1.0, 0.0),
                               (y - wall, 0.0, 1.0), (side - wall - y, 0.0, -1.0)):
            if dist_w < field_range - contact:
                s = k_rep * (field_range - contact - dist_w) / span
                fx[i] += s * wx
                fy[i] += s * wy
        if has_goal[i]:
            gx = goal[i, 0] - x
            gy = goal[i, 1] - y
            g = math.hypot(gx, gy)
            dgoal[i] = g
            if g > 0.0:
                fx[i] += gx / g
                fy[i] += gy / g
        heading[i] = math.atan2(fy[i], fx[i])
    return heading, rep, dgoal


@njit(cache=True)
def control(pos, theta, goal, has_goal, alive, escape_until, escape_heading, sensing, front,
            angle_sum, field, field_dgoal, blocked_turn, t, dt, vmax, w_turn, wheel_base,
            turn_threshold, k_heading, vel):
    """Wheel commands: turn in place on a large heading error, else drive with proportional
    steering; wheels saturate at vmax. The heading aimed at is the goal's, or (nav mode
    `field`, `field` holding the headings and `field_dgoal` the distances to goal the field
    computed, the same doubles) the potential field's. Thesis Alg. 2 overrides when
    an obstacle is ahead: stop and rotate away from it (mode `alg2`: by the sign of the summed
    sensor angles; mode `field`: towards the field's heading), but by at most one full turn
    while it stays blocked (`blocked_turn`, radians, kept per robot): a robot boxed in waits
    for the stuck detector's escape instead of spinning its battery away. Writes body
    velocities (vx, vy, w) into `vel` (N(+1), 3); returns the distance to goal."""
    n = pos.shape[0]
    use_field = field.shape[0] == n
    v = np.zeros(n)
    w = np.zeros(n)
    dgoal = np.zeros(n)
    for i in range(n):
        if not alive[i]:
            continue
        if sensing[i]:
            w[i] = w_turn
        if not has_goal[i]:
            continue
        dx = goal[i, 0] - pos[i, 0]
        dy = goal[i, 1] - pos[i, 1]
        d = field_dgoal[i] if use_field else math.hypot(dx, dy)
        dgoal[i] = d
        escaping = escape_until[i] > t
        if escaping:
            desired = escape_heading[i]
        elif use_field:
            desired = field[i]
        else:
            desired = math.atan2(dy, dx)
        err = (desired - theta[i] + math.pi) % (2 * math.pi) - math.pi
        if abs(err) > turn_threshold:
            vi = 0.0
            wi = w_turn if err > 0 else (-w_turn if err < 0 else 0.0)
        else:
            vi = vmax if escaping else min(vmax, d / dt)
            wi = min(max(k_heading * err, -w_turn), w_turn)
        if front[i]:
            vi = 0.0
            if use_field and not escaping:
                wi = w_turn if err > 0 else -w_turn
            else:
                wi = -w_turn if angle_sum[i] > 0 else w_turn
            if blocked_turn[i] >= 2 * math.pi:
                wi = 0.0
            blocked_turn[i] += abs(wi) * dt
        else:
            blocked_turn[i] = 0.0
        v[i] = vi
        w[i] = wi
    _wheels(v, w, theta, wheel_base, vmax, vel)
    return dgoal


def steer_grid(n, side, radius, sensor_range, field_on, field_range):
    """What `steer` searches pairs with, chosen once for a run (plain Python, the kernels'
    own arithmetic): the cut, the wider of the sensors' reach (2 radius + range) and, with
    the field on, its range x FIELD_CUT; and the grid of chain heads grid.pairs_in keeps
    (grid.pair_grid)."""
    cut = 2 * radius + sensor_range
    if field_on:
        cut = max(field_range * FIELD_CUT, cut)
    return cut, pair_grid(n, side, cut)


@njit(cache=True, aot=(
    "(f8[:, :], f8[:], f8, f8, f8, i8, f8, b1, f8, f8, f8, f8, i4[:, ::1], f8[:, ::1], "
    "f8[:, ::1], b1[:, ::1], i8[:, ::1], b1[:, ::1], i8, f8, f8, f8, f8, f8, f8, f8[:, ::1]) "
    "-> none"))
def steer(pos, theta, radius, sensor_range, side, n_sensors, front_half_angle, field_on,
          field_range, k_rep, k_tan, cut, head, goal, F, B, Z, M, t, dt, vmax, w_turn,
          wheel_base, turn_threshold, k_heading, vel):
    """A tick's sensing and wheel commands in one call: `proximity`, the field's headings
    (nav mode `field`: `field_on`) and `control`, with the sensing robots read from their
    states (the `senses` flag), over one neighbour search at `cut` in `head` (steer_grid).
    Writes proximity's four arrays and control's distance to goal into their lanes' rows
    (kernels/lanes.py: in_collision, front, angle_sum, away, dgoal), and reads the robots'
    from theirs."""
    has_goal, alive = B[ln.B_HAS_GOAL], B[ln.B_ALIVE]
    escape_until, state = Z[ln.Z_ESCAPE_UNTIL], Z[ln.Z_STATE]
    escape_heading, blocked_turn = F[ln.F_ESCAPE_HEADING], F[ln.F_BLOCKED_TURN]
    senses = M[ln.M_SENSES]
    cand_i, cand_j = pairs_in(pos, side, cut, head)
    hits = proximity(pos, theta, radius, sensor_range, side, n_sensors, front_half_angle, cand_i,
                     cand_j)
    field = field_dgoal = np.zeros(0)
    if field_on:
        field, _, field_dgoal = field_headings(pos, goal, has_goal, radius, field_range, side,
                                               k_rep, k_tan, cand_i, cand_j)
    n = pos.shape[0]
    sensing = np.empty(n, np.bool_)
    for i in range(n):
        sensing[i] = senses[state[i]]
    dgoal = control(pos, theta, goal, has_goal, alive, escape_until, escape_heading, sensing,
                    hits[1], hits[2], field, field_dgoal, blocked_turn, t, dt, vmax, w_turn,
                    wheel_base, turn_threshold, k_heading, vel)
    B[ln.B_IN_COLLISION][:] = hits[0]
    B[ln.B_FRONT][:] = hits[1]
    F[ln.F_ANGLE_SUM][:] = hits[2]
    F[ln.F_AWAY][:] = hits[3]
    F[ln.F_DGOAL][:] = dgoal


@njit(cache=True, inline="always")
def _wheels(v, w, theta, wheel_base, vmax, vel):
    """Saturate the wheels at vmax (scaling v and w together) and write body velocities."""
    for i in range(v.shape[0]):
        half = w[i] * wheel_base / 2
        m = max(abs(v[i] - half), abs(v[i] + half)) / vmax
        if m > 1.0:
            v[i] /= m
            w[i] /= m
        vel[i, 0] = v[i] * math.cos(theta[i])
        vel[i, 1] = v[i] * math.sin(theta[i])
        vel[i, 2] = w[i]


@njit(cache=True, aot=(
    "(f8[:, ::1], b1[:, ::1], i8[:, ::1], b1[:, ::1], i8, f8, i8, i8, i8, f8, f8) -> b1"))
def progress(F, B, Z, M, t, prog, window, fallback_ticks, park_ticks, fallback_radius, area):
    """Stuck detection: no 0.05 m of progress toward the goal within the window. Also the
    terminate rules (near the slot after fallback_ticks; anywhere after park_ticks), and the
    crowded station: bound for a sink or dock (the `to_station` flag of its state), within
    2 x `area` of it, or within 3 x `area` with something in its sensors (`in_collision`).
    Fills the (term, stuck, crowded) masks, not exclusive; returns whether any is set.
    Updates the trackers in place. The arrays are the lanes' rows (kernels/lanes.py: F, B, Z
    and the states' flags M)."""
    has_goal, alive, front = B[ln.B_HAS_GOAL], B[ln.B_ALIVE], B[ln.B_IN_COLLISION]
    term, stuck, crowded = B[ln.B_TERM], B[ln.B_STUCK], B[ln.B_CROWDED]
    escape_until, state = Z[ln.Z_ESCAPE_UNTIL], Z[ln.Z_STATE]
    best_tick, term_since = Z[ln.Z_BEST_TICK], Z[ln.Z_TERM_SINCE]
    dgoal, best_d, home_best = F[ln.F_DGOAL], F[ln.F_BEST_D], F[ln.F_HOME_BEST]
    reach = F[ln.F_REACH]
    going_home, at_station = M[ln.M_GOING_HOME], M[ln.M_TO_STATION]
    n = has_goal.shape[0]
    term[:] = False
    stuck[:] = False
    crowded[:] = False
    for i in range(n):
        if (has_goal[i] and alive[i] and at_station[state[i]] and reach[i] >= area
                and (dgoal[i] <= CROWD_NEAR * area or (front[i] and dgoal[i] <= CROWD_FAR * area))):
            crowded[i] = True
        # tracked: moving toward a goal and not in an escape manoeuvre
        if not (has_goal[i] and alive[i] and escape_until[i] <= t):
            continue
        d = dgoal[i]
        if d < best_d[i] - prog:
            best_d[i] = d
            best_tick[i] = t
        if going_home[state[i]]:
            if d < home_best[i] - prog:
                home_best[i] = d
                term_since[i] = t
            if (t - best_tick[i] >= fallback_ticks and d < fallback_radius) or \
                    t - term_since[i] >= park_ticks:
                term[i] = True
        if t - best_tick[i] >= window:
            stuck[i] = True
    return bool(term.any() or stuck.any() or crowded.any())
