"""The robots' per-robot arrays, packed by dtype: one 2-D block of float64 (F), one of bool (B)
and one of int64 (Z), a row an array, named below; and one of bool by state code for the
states' flags (M).

The engine, its robots' arrays and its progress monitor keep their arrays as rows of these
blocks (views: written in place, never rebound), and the per-tick kernels take the blocks and
name the rows they read. A compiled call unboxes each array argument it is given (~58 ns
each on the 2-core machine, a tuple's more), and the tick's five busiest calls took some 75;
now they take about 30.
"""

from __future__ import annotations

import numpy as np

# each block's rows (a name added below needs its count raised: the unpacking checks it)
N_F, N_B, N_Z = 15, 14, 10
# float64 rows
(F_BATTERY, F_DRAIN, F_DISTANCE, F_MIN_BATTERY, F_REACH, F_TAIL, F_MEM_REACH, F_PARTNER_D,
 F_ANGLE_SUM, F_AWAY, F_DGOAL, F_BEST_D, F_HOME_BEST, F_ESCAPE_HEADING, F_BLOCKED_TURN) = range(N_F)
# bool rows
(B_ALIVE, B_CAN_HEAR, B_HAS_GOAL, B_MEM_HAS_GOAL, B_WANT_PARTNER, B_PARKED, B_WAITING,
 B_ARRIVED, B_LOW, B_IN_COLLISION, B_FRONT, B_TERM, B_STUCK, B_CROWDED) = range(N_B)
# int64 rows (Z: the integers)
(Z_STATE, Z_WAKE_AT, Z_PARTNER, Z_FOLLOW, Z_BUFFER_N, Z_BEST_TICK, Z_TERM_SINCE, Z_ESCAPE_UNTIL,
 Z_STUCK_COUNT, Z_WOKEN) = range(N_Z)
# the states' flags (core/controller.py StateInfo), a row each over the state codes
MASKS = ("senses", "checked", "decides", "going_home", "to_station")
M_SENSES, M_CHECKED, M_DECIDES, M_GOING_HOME, M_TO_STATION = range(len(MASKS))


class Lanes:
    """The three blocks for n robots (zeros: each owner fills its rows) and the states'
    flags, from a vocabulary's masks (core/controller.py Vocabulary.masks)."""

    def __init__(self, n: int, masks: dict[str, np.ndarray]):
        self.f = np.zeros((N_F, n))
        self.b = np.zeros((N_B, n), bool)
        self.i = np.zeros((N_Z, n), np.int64)
        self.m = np.ascontiguousarray(np.stack([masks[k] for k in MASKS]), dtype=bool)

    @property
    def blocks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(float64, bool, int64, flags): what a kernel is given."""
        return self.f, self.b, self.i, self.m
