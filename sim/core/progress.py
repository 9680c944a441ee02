"""Guaranteed progress: the stuck detector, its escape manoeuvre and the terminate fallbacks.

A moving robot that has not come `nav.stuck_progress` closer to its goal within
`nav.stuck_window` is stuck: it logs a `stuck` event and escapes for `nav.escape_time` along the
heading away from its obstacles (plus seeded jitter). Where a crowd makes a goal unreachable the
detector resolves it (docs/decisions.md, "Obstacle avoidance and guaranteed progress").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from swarmlog.numba_setup import bind
from swarmlog.sim.config import Config
from swarmlog.sim.core.controller import Vocabulary
from swarmlog.sim.core.robots import RobotArrays
from swarmlog.sim.core.types import Event
from swarmlog.sim.kernels import lanes as ln
from swarmlog.sim.kernels import motion as kernels
from swarmlog.sim.kernels.lanes import Lanes
from swarmlog.sim.kernels.motion import CROWD_FAR, CROWD_NEAR
from swarmlog.sim.world.sensing import Proximity

INF = math.inf
RECHARGE_CROWD = 4  # x area_radius: a robot bound for the dock stuck this close is recharged
MAKE_WAY_RADIUS = 0.45  # m centre to centre: waiting robots this close to a stuck one move


def ticks_of(seconds: float, dt: float) -> int:
    return int(round(seconds / dt))


@dataclass
class Verdicts:
    """What the detector found this tick, for the robots' next decisions."""

    arrived: list[int]  # counts as having reached its goal (parked, crowded area, near a cell)
    giveup: list[int]  # gives up the cell it was exploring
    events: list[Event]
    make_way: list[tuple[int, tuple[float, float]]]  # waiting robot, where the one it blocks is


class ProgressMonitor:
    """Per-robot progress trackers, reset whenever a robot's goal or state changes."""

    def __init__(self, cfg: Config, n: int, stations: np.ndarray, rng: np.random.Generator,
                 vocabulary: Vocabulary, r: RobotArrays, lanes: Lanes, prox: Proximity):
        """`r`, `prox` and the lanes (kernels/lanes.py) are the engine's arrays, kept by it and
        written in place, that the detector reads every tick; its own trackers are rows of the
        lanes too."""
        nav, dt = cfg.nav, cfg.run.dt
        self.rng = rng
        masks = vocabulary.masks  # what the states mean here: the controller's declaration
        self.names = vocabulary.state_names
        # (the flags the kernel reads, to_station and going_home, it reads off the lanes)
        self.recharging, self.exploring = masks["recharging"], masks["exploring"]
        self.stations = stations  # sinks and docks: nobody parks in their approach
        self.keepout = cfg.robots.slot_keepout
        self.area = cfg.world.area_radius
        self.progress = nav.stuck_progress
        self.give_up = nav.stuck_give_up
        self.window = ticks_of(nav.stuck_window, dt)
        self.escape_ticks = ticks_of(nav.escape_time, dt)
        self.fallback_ticks = ticks_of(cfg.terminate.fallback_after, dt)
        self.park_anywhere_ticks = ticks_of(cfg.terminate.give_up_after, dt)
        self.fallback_radius = cfg.terminate.fallback_radius
        F, B, Z = lanes.f, lanes.b, lanes.i
        self.best_d, self.home_best = F[ln.F_BEST_D], F[ln.F_HOME_BEST]
        self.best_d[:] = self.home_best[:] = np.inf  # (home_best: not reset by escapes)
        self.best_tick, self.stuck_count = Z[ln.Z_BEST_TICK], Z[ln.Z_STUCK_COUNT]
        self.escape_until = Z[ln.Z_ESCAPE_UNTIL]
        self.escape_until[:] = -1
        self.escape_heading = F[ln.F_ESCAPE_HEADING]
        self.blocked_turn = F[ln.F_BLOCKED_TURN]  # rad turned while blocked ahead (control kernel)
        self.term_since = Z[ln.Z_TERM_SINCE]  # tick of the last real progress home
        self._w = tuple(memoryview(a) for a in (self.best_d, self.best_tick, self.term_since,
                                                self.home_best, self.stuck_count,
                                                self.escape_until, self.blocked_turn))
        self._flags = (B[ln.B_TERM], B[ln.B_STUCK], B[ln.B_CROWDED])
        self._r, self._dgoal, self._prox = r, F[ln.F_DGOAL], prox
        self._k_progress = None  # the kernel's compiled code, bound at its first call
        # the kernel's arguments but the tick, gathered once
        self._kernel_args = (lanes.blocks, (self.progress, self.window, self.fallback_ticks,
                                            self.park_anywhere_ticks, self.fallback_radius,
                                            self.area))

    def reset(self, i: int, tick: int) -> None:
        """Robot i has a new goal or state: its tracking starts again (at every such decision:
        through memoryviews of the arrays, whose item stores cost about half numpy's)."""
        best_d, best_tick, term_since, home_best, stuck_count, escape_until, blocked_turn = self._w
        best_d[i] = home_best[i] = INF
        best_tick[i] = term_since[i] = tick
        stuck_count[i] = 0
        escape_until[i] = -1
        blocked_turn[i] = 0.0

    def _clear_of_stations(self, pos: np.ndarray) -> np.ndarray:
        """For the given positions (k, 2): farther than the keepout from every sink and dock."""
        st = self.stations
        d = np.hypot(pos[:, None, 0] - st[None, :, 0], pos[:, None, 1] - st[None, :, 1])
        return d.min(axis=1) >= self.keepout

    def check(self, t: int, pos: np.ndarray) -> Verdicts | None:
        """Detect, escape, report (None: nothing to report, most ticks). Updates the trackers
        in place."""
        # crowded: at a sink or dock whose crowd blocks the way: served at the crowd's edge
        term, stuck, crowded = self._flags
        before, after = self._kernel_args
        a = (*before, t, *after)
        if not (self._k_progress or bind(self, "_k_progress", kernels.progress, a))(*a):
            return None
        r, dgoal, prox = self._r, self._dgoal, self._prox
        out = Verdicts([], [], [], [])
        if crowded.any():
            out.arrived.extend(np.flatnonzero(crowded).tolist())
        if term.any():  # never park where others must get through: sinks and docks
            cand = np.flatnonzero(term)
            term[cand] = self._clear_of_stations(pos[cand])
            out.arrived.extend(np.flatnonzero(term).tolist())
            stuck &= ~term  # parking, not stuck; but one that may not park here is stuck
        if not stuck.any():
            return out
        for i in np.flatnonzero(stuck & ~crowded).tolist():
            self._escape(i, t, dgoal[i], prox, r, out)
            self._make_way(i, pos, r, out)
        return out

    def _make_way(self, i: int, pos: np.ndarray, r: RobotArrays, out: Verdicts) -> None:
        """Waiting robots (parked, or available with nothing to do) next to a stuck one step
        aside for it (then go back)."""
        parked = np.flatnonzero(r.waiting)
        if not len(parked):
            return
        d = np.hypot(pos[parked, 0] - pos[i, 0], pos[parked, 1] - pos[i, 1])
        for j in parked[d <= MAKE_WAY_RADIUS].tolist():
            out.make_way.append((j, (float(pos[i, 0]), float(pos[i, 1]))))

    def _escape(self, i: int, t: int, d: float, prox: Proximity, r: RobotArrays,
                out: Verdicts) -> None:
        self.stuck_count[i] += 1
        jitter = float(self.rng.uniform(-math.pi / 2, math.pi / 2))
        base = float(prox.away[i]) if prox.in_collision[i] else float(self.rng.uniform(-math.pi, math.pi))
        self.escape_heading[i] = base + jitter
        self.escape_until[i] = t + self.escape_ticks
        self.blocked_turn[i] = 0.0  # the escape may turn again
        self.best_tick[i] = t + self.escape_ticks
        self.best_d[i] = np.inf
        giveup = self.stuck_count[i] >= self.give_up
        resolution = "escape"
        crowd = (CROWD_NEAR if self.stuck_count[i] < self.give_up else CROWD_FAR) * self.area
        if self.recharging[r.state[i]]:  # an escape costs the energy it came for: served here
            crowd = max(crowd, RECHARGE_CROWD * self.area)
        if r.reach[i] >= self.area and d <= crowd:
            resolution = "arrived_crowded"  # a crowd at a sink, dock or exchange point
        elif giveup and self.exploring[r.state[i]]:
            resolution = "arrived_near" if d <= self.area else "gave_up_cell"
        out.events.append(Event("stuck", i, (("state", self.names[r.state[i]]),
                                             ("count", int(self.stuck_count[i])),
                                             ("goal_dist", float(d)),
                                             ("resolution", resolution))))
        if resolution.startswith("arrived"):
            out.arrived.append(i)
        elif resolution == "gave_up_cell":
            out.giveup.append(i)
