"""The engine's per-robot arrays (what the compiled kernels read), derived from each robot's view.

A robot's memory (owned by its controller) is the one owner of its task state. These arrays are
a projection of its view (core/controller.py View), written by `derive` and nowhere else, plus
one refinement that needs the
swarm's positions: a relayer that has come within a metre of its gatherer steers at the gatherer
itself rather than at the exchange point (`steer_followers`, at the start of every tick; a
decision re-derives the robot's arrays, and with them its steering target, from its Mem).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarmlog.numba_setup import bind
from swarmlog.sim.core.controller import View
from swarmlog.sim.kernels import lanes as ln
from swarmlog.sim.kernels import motion as kernels
from swarmlog.sim.kernels.lanes import Lanes

FOLLOW_RADIUS = 1.0  # m: a follower this close to its partner steers at the partner
FOLLOW_GAP = 0.12  # m between the two bodies' edges when a follower has closed in


@dataclass
class RobotArrays:
    state: np.ndarray  # int64 state code
    goal: np.ndarray  # (n, 2) steering target
    has_goal: np.ndarray
    reach: np.ndarray  # m: the target counts as reached this close
    tail: np.ndarray  # m from the goal on to a dock (battery check)
    wake_at: np.ndarray  # tick of the robot's next timer, -1 none
    partner: np.ndarray
    follow: np.ndarray  # partner to close in on, -1 none
    want_partner: np.ndarray  # a gatherer waiting for its relayer to come within transfer range
    parked: np.ndarray
    waiting: np.ndarray  # standing still with nothing to do but wait: steps aside when asked
    buffer_n: np.ndarray  # units held
    mem_goal: np.ndarray  # (n, 2) the goal in memory (goal differs for a follower closing in)
    mem_has_goal: np.ndarray
    mem_reach: np.ndarray
    followers: int = 0  # robots with follow >= 0, to skip the follow pass when none

    @classmethod
    def create(cls, n: int, reach: float, lanes: Lanes) -> RobotArrays:
        """The arrays for n robots: rows of the lanes' blocks (kernels/lanes.py), but the
        goals (n, 2)."""
        F, B, Z = lanes.f, lanes.b, lanes.i
        F[ln.F_REACH] = F[ln.F_MEM_REACH] = reach
        Z[ln.Z_WAKE_AT] = Z[ln.Z_PARTNER] = Z[ln.Z_FOLLOW] = -1
        return cls(state=Z[ln.Z_STATE], goal=np.zeros((n, 2)), has_goal=B[ln.B_HAS_GOAL],
                   reach=F[ln.F_REACH], tail=F[ln.F_TAIL], wake_at=Z[ln.Z_WAKE_AT],
                   partner=Z[ln.Z_PARTNER], follow=Z[ln.Z_FOLLOW],
                   want_partner=B[ln.B_WANT_PARTNER], parked=B[ln.B_PARKED],
                   waiting=B[ln.B_WAITING], buffer_n=Z[ln.Z_BUFFER_N],
                   mem_goal=np.zeros((n, 2)), mem_has_goal=B[ln.B_MEM_HAS_GOAL],
                   mem_reach=F[ln.F_MEM_REACH])

    def __post_init__(self) -> None:
        # the same buffers as memoryviews, for derive's writes of one robot's Python numbers (a
        # numpy item store costs 35-70 ns, a memoryview's 20-50; the kernels read the arrays)
        self._w = tuple(memoryview(a) for a in (
            self.state, self.buffer_n, self.wake_at, self.partner, self.follow, self.want_partner,
            self.parked, self.waiting, self.has_goal, self.mem_has_goal, self.goal, self.mem_goal,
            self.reach, self.mem_reach, self.tail))
        self._k_follow = None  # (numba_setup.bind)

    def derive(self, i: int, m: View) -> None:
        """Robot i's arrays from its view: the only writer of these arrays but the follow pass."""
        (state, buffer_n, wake_at, partner, follow, want_partner, parked, waiting, has_goal,
         mem_has_goal, goal, mem_goal, reach, mem_reach, tail) = self._w
        (state[i], g, r, t, wake_at[i], partner[i], f, want_partner[i], parked[i], waiting[i],
         units, _) = m
        buffer_n[i] = len(units)
        if (f >= 0) != (follow[i] >= 0):
            self.followers += 1 if f >= 0 else -1
        follow[i] = f
        if g is None:
            has_goal[i] = mem_has_goal[i] = False
        else:
            has_goal[i] = mem_has_goal[i] = True
            x, y = g
            goal[i, 0] = mem_goal[i, 0] = x
            goal[i, 1] = mem_goal[i, 1] = y
            reach[i] = mem_reach[i] = r
            tail[i] = t

    def steer_followers(self, pos: np.ndarray, radius: float) -> None:
        """A relayer near its gatherer closes in on it rather than on the exchange point (also
        when it got there first and waits)."""
        if self.followers:
            a = (pos, self.follow, self.has_goal, self.mem_goal, self.mem_has_goal,
                 self.mem_reach, self.goal, self.reach, FOLLOW_RADIUS, 2 * radius + FOLLOW_GAP)
            (self._k_follow or bind(self, "_k_follow", kernels.follow_targets, a))(*a)
