"""What a tick records of the robots (numba): the poses as the log holds them, the distance,
turn and battery since the last tick (odometry), and the end-of-tick tally of states and the
logged arrays. Split from kernels/motion.py, which steers."""

from __future__ import annotations

import math

import numpy as np

from swarmlog.numba_setup import njit
from swarmlog.sim.kernels.lanes import (
    B_ALIVE,
    B_PARKED,
    F_BATTERY,
    F_DISTANCE,
    F_DRAIN,
    F_MIN_BATTERY,
    M_SENSES,
    Z_BUFFER_N,
    Z_STATE,
)


@njit(cache=True, aot="(f8[:, :], f8[:], f8[:, ::1], f8[::1], f4[:, ::1]) -> none")
def poses(pos, theta, p64, th64, logged):
    """The poses as the log holds them, float32 rows x, y, theta into `logged` (3, N), and as
    float64 of those same values into `p64` and `th64` (odometry measures what the log holds):
    one pass for ten numpy calls. The caller makes `logged` (a new array a tick, as the
    tick's output keeps it): an array a kernel hands back costs numba a call into Python to
    box it, ~0.5 us, more than numpy takes to make it."""
    n = pos.shape[0]
    for i in range(n):
        logged[0, i] = np.float32(pos[i, 0])
        logged[1, i] = np.float32(pos[i, 1])
        logged[2, i] = np.float32(theta[i])
        p64[i, 0] = np.float64(logged[0, i])
        p64[i, 1] = np.float64(logged[1, i])
        th64[i] = np.float64(logged[2, i])


@njit(cache=True, aot=(
    "(f8[:, ::1], f8[:, ::1], f8[::1], f8[::1], f8[:, ::1], b1[:, ::1], i8[:, ::1], b1[:, ::1], "
    "f8, f8, f8, b1) -> i8"))
def odometry(p64, prev, th, prev_th, F, B, Z, M, lam, per_radian, sense_cost, first):
    """Distance moved and angle turned since the last tick (from the logged float32 poses) and
    the battery drain: lam per metre, per_radian per radian turned, sense_cost per tick spent
    sensing (the robots whose state the `senses` flag marks). Updates the lanes' rows in place
    (kernels/lanes.py: F, B, Z and the states' flags M); returns how many batteries hit 0."""
    battery, drain = F[F_BATTERY], F[F_DRAIN]
    distance, min_battery = F[F_DISTANCE], F[F_MIN_BATTERY]
    alive, state, senses = B[B_ALIVE], Z[Z_STATE], M[M_SENSES]
    n = p64.shape[0]
    empty = 0
    for i in range(n):
        d = 0.0 if first else math.hypot(p64[i, 0] - prev[i, 0], p64[i, 1] - prev[i, 1])
        distance[i] += d
        if alive[i]:
            used = lam * d
            if not first and per_radian > 0.0:
                turn = (th[i] - prev_th[i] + math.pi) % (2 * math.pi) - math.pi
                used += per_radian * abs(turn)
            if senses[state[i]]:
                used += sense_cost
            battery[i] -= used * drain[i]
            if battery[i] <= 0.0:
                empty += 1
        if battery[i] < min_battery[i]:
            min_battery[i] = battery[i]
    return empty


@njit(cache=True, aot=(
    "(i8[:, ::1], f8[:, ::1], b1[:, ::1], i8[:, ::1], f4[::1], u2[::1], u1[::1]) -> b1"))
def tally(state_ticks, F, B, Z, battery32, buffer16, state8):
    """The end of a tick's decisions: a tick in its state counted for every robot, the logged
    arrays (battery float32, buffer uint16, state uint8, into the caller's new arrays, as
    `poses` writes its), and whether the swarm has settled (no unit held anywhere, every
    living robot parked: with every cell visited, the run is complete), in one pass; from the
    lanes' rows (kernels/lanes.py)."""
    state, battery, buffer_n = Z[Z_STATE], F[F_BATTERY], Z[Z_BUFFER_N]
    parked, alive = B[B_PARKED], B[B_ALIVE]
    n = state.shape[0]
    held = 0
    all_parked = True
    for i in range(n):
        state_ticks[i, state[i]] += 1
        battery32[i] = np.float32(battery[i])
        buffer16[i] = np.uint16(buffer_n[i])
        state8[i] = np.uint8(state[i])
        held += buffer_n[i]
        if alive[i] and not parked[i]:
            all_parked = False
    return held == 0 and all_parked
