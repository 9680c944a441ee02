"""The tick loop: sense all, decide (woken robots, in id order), act, step physics."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from swarmlog.sim import fsm, kernels
from swarmlog.sim.cells import CellTable
from swarmlog.sim.comm import Radio
from swarmlog.sim.config import Config, energy_capacity, timeout_seconds
from swarmlog.sim.fsm import Effects, FsmParams, Mem, Obs, replace
from swarmlog.sim.physics import Physics
from swarmlog.sim.sensing import ProximitySensors
from swarmlog.sim.types import (
    Event,
    Message,
    MessageRecord,
    State,
    TickOutput,
    Transition,
)
from swarmlog.sim.world import World, build_world

N_STATES = len(State)
_DISPATCH, _SENSE, _TERMINATE = int(State.DISPATCH), int(State.SENSE), int(State.TERMINATE)
_CHECKED = np.zeros(N_STATES, dtype=bool)
_CHECKED[[s.value for s in fsm.MOVING_CHECKED]] = True


def _ticks(seconds: float, dt: float) -> int:
    return int(round(seconds / dt))


@dataclass
class Counters:
    """What the simulator counts in memory, for cross-checking the metrics computed from logs."""

    distance: np.ndarray
    state_ticks: np.ndarray  # (N, n_states)
    deposits_by_robot: np.ndarray  # (N, 2) gatherer, relayer
    recharges: np.ndarray
    min_battery: np.ndarray
    units_sensed: int = 0
    units_lost: int = 0
    dead: int = 0
    stuck: int = 0
    messages_sent: int = 0

    @property
    def deposits(self) -> dict[str, int]:
        """Units deposited at the sink by role."""
        g, r = self.deposits_by_robot.sum(axis=0).tolist()
        return {"gatherer": int(g), "relayer": int(r)}


def fsm_params(cfg: Config) -> FsmParams:
    dt = cfg.run.dt
    return FsmParams(
        capacity=energy_capacity(cfg), lam=cfg.energy.lambda_, margin=cfg.energy.margin,
        reserve=cfg.energy.reserve, buffer_capacity=cfg.robots.buffer_capacity,
        sinks=tuple(tuple(p) for p in cfg.world.sinks), docks=tuple(tuple(p) for p in cfg.world.docks),
        xps=tuple(tuple(p) for p in cfg.world.exchange_points), strategy=int(cfg.task.strategy),
        far_threshold=float(cfg.task.far_threshold), area_radius=cfg.world.area_radius,
        reach=cfg.nav.reach, term_reach=cfg.terminate.reach,
        timeout_ticks=_ticks(timeout_seconds(cfg), dt), sense_ticks=_ticks(cfg.task.sense_time, dt),
        transfer_ticks=_ticks(cfg.task.transfer_time, dt), transfer_range=cfg.task.transfer_range,
        rendezvous_ticks=_ticks(cfg.task.rendezvous_timeout, dt),
        request_slack_ticks=_ticks(cfg.task.request_slack, dt),
        charge_ticks=_ticks(cfg.energy.charge_time, dt),
    )


class Simulation:
    """One run. `step()` advances one control tick and returns what happened in it."""

    def __init__(self, cfg: Config):
        self.cfg = cfg
        seeds = np.random.SeedSequence(cfg.run.seed).spawn(4)
        rng_world, rng_comm, self.rng_tie, _rng_faults = (np.random.default_rng(s) for s in seeds)
        self.world: World = build_world(cfg, rng_world)
        self.params = fsm_params(cfg)
        self.cells = CellTable(self.world)
        n = cfg.robots.count
        self.n = n
        self.dt = cfg.run.dt
        self.physics = Physics(self.world.slots, self.world.side, cfg.robots.radius, self.dt,
                               cfg.run.physics_substeps)
        self.sensors = ProximitySensors(cfg.sensors.proximity_count, cfg.sensors.proximity_range,
                                        cfg.robots.radius, self.world.side,
                                        cfg.nav.front_half_angle)
        self.radio = Radio(n, cfg.comm.range, cfg.comm.hop_limit, cfg.comm.loss, rng_comm,
                           self.world.side)
        self.mems = [Mem(id=i, slot=(float(s[0]), float(s[1])), reach=cfg.nav.reach)
                     for i, s in enumerate(self.world.slots)]
        cap = self.params.capacity
        self.battery = np.full(n, cap, dtype=np.float64)
        self.state = np.zeros(n, dtype=np.int64)
        self.alive = np.ones(n, dtype=bool)
        self.goal = np.zeros((n, 2))
        self.has_goal = np.zeros(n, dtype=bool)
        self.reach = np.full(n, cfg.nav.reach)
        self.tail = np.zeros(n)
        self.follow = np.full(n, -1, dtype=np.int64)
        self.followers = 0  # robots with follow >= 0, to skip the follow pass when none
        self.partner = np.full(n, -1, dtype=np.int64)
        self.wake_at = np.full(n, -1, dtype=np.int64)
        self.want_partner = np.zeros(n, dtype=bool)
        self.parked = np.zeros(n, dtype=bool)
        self.buffer_n = np.zeros(n, dtype=np.int64)
        self.best_d = np.full(n, np.inf)
        self.best_tick = np.zeros(n, dtype=np.int64)
        self.stuck_count = np.zeros(n, dtype=np.int64)
        self.escape_until = np.full(n, -1, dtype=np.int64)
        self.escape_heading = np.zeros(n)
        self.drain = np.ones(n)
        self.can_hear = np.ones(n, dtype=bool)
        self.pending: dict[int, dict] = {}
        self.server: list[tuple[int, int, int, str, int]] = []  # cell, colour, robot, role, tick
        self.tick = 0
        self.done = False
        self.outcome = ""
        self.end_tick = -1
        self.max_ticks = _ticks(cfg.run.time_limit, self.dt)
        self._pos32_prev: np.ndarray | None = None
        self.counters = Counters(distance=np.zeros(n), state_ticks=np.zeros((n, N_STATES), np.int64),
                                 deposits_by_robot=np.zeros((n, 2), np.int64),
                                 recharges=np.zeros(n, np.int64), min_battery=np.full(n, cap))
        nav = cfg.nav
        self.vmax = cfg.robots.max_speed
        self.wheel_base = cfg.robots.wheel_base
        self.w_turn = nav.turn_speed * 2 * self.vmax / self.wheel_base
        self.window_ticks = _ticks(nav.stuck_window, self.dt)
        self.escape_ticks = _ticks(nav.escape_time, self.dt)
        self.fallback_ticks = _ticks(cfg.terminate.fallback_after, self.dt)
        self.park_anywhere_ticks = _ticks(cfg.terminate.give_up_after, self.dt)
        self.term_since = np.zeros(n, dtype=np.int64)  # tick of the last real progress home
        self.home_best = np.full(n, np.inf)  # not reset by escapes, unlike best_d
        self._stations = np.vstack([self.world.sinks, self.world.docks])
        self.faults = sorted(cfg.faults, key=lambda f: (f.start, f.robot))
        self._faults_applied = 0

    # ---------------------------------------------------------------- the tick
    def step(self) -> TickOutput:
        if self.done:
            raise RuntimeError("the run has ended")
        t = self.tick
        out_tr: list[Transition] = []
        out_msg: list[MessageRecord] = []
        out_ev: list[Event] = []
        self._out = (out_tr, out_msg, out_ev)

        pos, theta = self.physics.read()
        pos32 = pos.astype(np.float32)
        p64 = pos32.astype(np.float64)
        first = self._pos32_prev is None
        c = self.counters
        self._apply_faults(t, out_ev)
        empty = kernels.odometry(p64, p64 if first else self._pos32_prev, self.battery, self.alive,
                                 self.drain, self.params.lam, c.distance, c.min_battery, first)
        self._pos32_prev = p64
        if empty:
            for i in np.flatnonzero(self.alive & (self.battery <= 0.0)).tolist():
                self.battery[i] = 0.0
                mem, fx = fsm.kill(self.mems[i], t)
                self._apply(i, mem, fx, p64)
                self.alive[i] = False
                c.dead += 1
                c.units_lost += sum(1 for e in fx.events if e.kind == "data_lost")
                c.min_battery[i] = 0.0

        # messages: one hop
        inbox: dict[int, list[Message]] = {}
        if self.radio.active:
            deliveries, recs = self.radio.step(pos, self.can_hear & self.alive)
            out_msg.extend(recs)
            for r, m in deliveries:
                inbox.setdefault(r, []).append(m)

        # who must decide this tick
        self._update_follow(pos)
        p = self.params
        _, arrived, low, wake = kernels.wake_scan(
            pos, self.goal, self.has_goal, self.alive, self.reach, self.tail, self.battery,
            _CHECKED, self.state, self.wake_at, t, p.lam, p.margin, p.reserve, _DISPATCH)
        pd: dict[int, float] = {}
        if self.want_partner.any():
            wp = np.flatnonzero(self.want_partner)
            q = self.partner[wp]
            d = np.hypot(pos[q, 0] - pos[wp, 0], pos[q, 1] - pos[wp, 1])
            pd = dict(zip(wp.tolist(), d.tolist(), strict=True))
            wake[wp[d <= p.transfer_range]] = True
        if self.cells.free_count() > 0 and t % 10 == 0:
            wake |= self.parked
        wake &= self.alive
        woken = np.flatnonzero(wake).tolist()
        if inbox or self.pending:
            woken = sorted(set(woken) | set(inbox) | set(self.pending))
        for i in woken:
            if not self.alive[i]:
                self.pending.pop(i, None)
                continue
            extra = self.pending.pop(i, {})
            o = Obs(tick=t, x=float(pos[i, 0]), y=float(pos[i, 1]), battery=float(self.battery[i]),
                    cells=self.cells, arrived=bool(arrived[i]) or extra.get("arrived", False),
                    battery_low=bool(low[i]), inbox=tuple(inbox.get(i, ())),
                    partner_dist=pd.get(i, math.inf), handoff=extra.get("handoff", ""),
                    stuck_giveup=extra.get("giveup", False))
            mem, fx = fsm.decide(self.mems[i], o, p)
            self._apply(i, mem, fx, pos)

        kernels.count_states(self.counters.state_ticks, self.state)
        out = TickOutput(
            tick=t, x=pos32[:, 0].copy(), y=pos32[:, 1].copy(), theta=theta.astype(np.float32),
            battery=self.battery.astype(np.float32), buffer=self.buffer_n.astype(np.uint16),
            state=self.state.astype(np.uint8), transitions=out_tr, messages=out_msg, events=out_ev)
        self._check_end(t, out_ev)
        if not self.done:
            self._act(t, pos, theta)
        self.tick += 1
        return out

    def run(self) -> Iterator[TickOutput]:
        while not self.done:
            yield self.step()

    # ---------------------------------------------------------------- effects
    def _apply(self, i: int, mem: Mem, fx: Effects, pos: np.ndarray) -> None:
        t = self.tick
        out_tr, out_msg, out_ev = self._out
        old = self.mems[i]
        for src, dst, cause in fx.transitions:
            out_tr.append(Transition(i, src, dst, cause))
        cells = self.cells
        if fx.release >= 0:
            cells.release(fx.release)
            out_ev.append(Event("cell_released", i, (("cell", fx.release),)))
        if fx.claim >= 0:
            cells.claim(fx.claim, i)
            out_ev.append(Event("cell_claimed", i, (("cell", fx.claim),)))
        if fx.visit >= 0:
            cells.visit(fx.visit)
            out_ev.append(Event("cell_visited", i, (("cell", fx.visit),)))
        if fx.take_blob >= 0:
            cells.take_blob(fx.take_blob)
            self.counters.units_sensed += 1
        for e in fx.events:
            out_ev.append(e)
        if fx.deposit:
            role = fx.deposit_role
            for colour, cell in fx.deposit:
                self.server.append((cell, colour, i, role, t))
            self.counters.deposits_by_robot[i, 0 if role == "gatherer" else 1] += len(fx.deposit)
            out_ev.append(Event("deposit", i, (("role", role), ("units", len(fx.deposit)),
                                               ("cells", ",".join(str(c) for _, c in fx.deposit)))))
        if fx.recharge:
            out_ev.append(Event("recharge", i, (("battery_before", float(self.battery[i])),)))
            self.battery[i] = self.params.capacity
            self.counters.recharges[i] += 1
        for type_, addressee, payload in fx.send:
            rec = self.radio.send(type_, i, addressee, t, payload, transmit=bool(self.can_hear[i]))
            out_msg.append(rec)
            self.counters.messages_sent += 1
        self.mems[i] = mem
        if fx.handoff >= 0:
            self._handoff(i, fx.handoff, pos)
        self._sync(i, old)

    def _handoff(self, g: int, r: int, pos: np.ndarray) -> None:
        """The world moves the data from gatherer g to relayer r in one step: never in two buffers."""
        out_ev = self._out[2]
        mg, mr = self.mems[g], self.mems[r]
        d = float(np.hypot(*(pos[g] - pos[r])))
        if (self.alive[r] and mr.state == State.TO_EXCHANGE and mr.partner == g
                and d <= self.params.transfer_range + 0.1):
            units = mg.buffer
            self.mems[g] = replace(mg, buffer=())
            self.mems[r] = replace(mr, buffer=mr.buffer + units)
            self.buffer_n[g], self.buffer_n[r] = 0, len(mr.buffer) + len(units)
            out_ev.append(Event("data_transferred", g, (("to", r), ("units", len(units)))))
            self.pending.setdefault(g, {})["handoff"] = "ok"
            self.pending.setdefault(r, {})["handoff"] = "in"
        else:
            out_ev.append(Event("handoff_failed", g, (("to", r),)))
            self.pending.setdefault(g, {})["handoff"] = "failed"

    def _sync(self, i: int, old: Mem) -> None:
        m = self.mems[i]
        self.state[i] = int(m.state)
        self.buffer_n[i] = len(m.buffer)
        self.wake_at[i] = m.wake
        self.partner[i] = m.partner
        if (m.follow >= 0) != (self.follow[i] >= 0):
            self.followers += 1 if m.follow >= 0 else -1
        self.follow[i] = m.follow
        self.want_partner[i] = m.state == State.EXCHANGE and m.phase == "" and m.partner >= 0
        self.parked[i] = m.state == State.TERMINATE and m.phase == "parked"
        if m.goal is None:
            self.has_goal[i] = False
        else:
            self.has_goal[i] = True
            self.goal[i] = m.goal
            self.reach[i] = m.reach
            self.tail[i] = m.tail
        if m.goal != old.goal or m.state != old.state:
            self.best_d[i] = np.inf
            self.best_tick[i] = self.tick
            self.term_since[i] = self.tick
            self.home_best[i] = np.inf
            self.stuck_count[i] = 0
            self.escape_until[i] = -1

    def _update_follow(self, pos: np.ndarray) -> None:
        """A relayer near its gatherer closes in on it rather than on the exchange point."""
        if self.followers == 0:
            return
        f = np.flatnonzero((self.follow >= 0) & self.has_goal)
        q = self.follow[f]
        near = np.hypot(pos[q, 0] - pos[f, 0], pos[q, 1] - pos[f, 1]) < 1.0
        for i, j, close in zip(f.tolist(), q.tolist(), near.tolist(), strict=True):
            m = self.mems[i]
            if close:
                self.goal[i] = pos[j]
                self.reach[i] = 2 * self.cfg.robots.radius + 0.12
            elif m.goal is not None:
                self.goal[i] = m.goal
                self.reach[i] = m.reach

    def _apply_faults(self, t: int, out_ev: list[Event]) -> None:
        while self._faults_applied < len(self.faults):
            f = self.faults[self._faults_applied]
            if _ticks(f.start, self.dt) > t:
                break
            if f.kind == "mute":
                self.can_hear[f.robot] = False
            else:
                self.drain[f.robot] = f.factor
            out_ev.append(Event("fault", f.robot, (("kind", f.kind), ("factor", f.factor))))
            self._faults_applied += 1

    # ---------------------------------------------------------------- motion
    def _act(self, t: int, pos: np.ndarray, theta: np.ndarray) -> None:
        nav = self.cfg.nav
        prox = self.sensors.sense(pos, theta)
        sensing = self.state == _SENSE
        dgoal = kernels.control(
            pos, theta, self.goal, self.has_goal, self.alive, self.escape_until, self.escape_heading,
            sensing, prox.front, prox.angle_sum, t, self.dt, self.vmax, self.w_turn,
            self.wheel_base, nav.turn_threshold, nav.k_heading, self.physics.velocities)
        self._progress(t, pos, dgoal, prox)
        self.physics.apply_velocities()
        self.physics.step()

    def _clear_of_stations(self, pos: np.ndarray) -> np.ndarray:
        """For the given positions (k, 2): farther than the keepout from every sink and dock."""
        st = self._stations
        d = np.hypot(pos[:, None, 0] - st[None, :, 0], pos[:, None, 1] - st[None, :, 1])
        return d.min(axis=1) >= self.cfg.robots.slot_keepout

    def _progress(self, t: int, pos: np.ndarray, dgoal: np.ndarray, prox) -> None:
        """Guarantee progress: no robot stays stuck. Detect, escape, report."""
        term, stuck = kernels.progress(
            self.has_goal, self.alive, self.escape_until, self.state, _TERMINATE,
            dgoal, self.best_d, self.best_tick, self.home_best, self.term_since, t,
            self.cfg.nav.stuck_progress, self.window_ticks, self.fallback_ticks,
            self.park_anywhere_ticks, self.cfg.terminate.fallback_radius)
        if term.any():  # never park where others must get through: sinks and docks
            cand = np.flatnonzero(term)
            term[cand] = self._clear_of_stations(pos[cand])
            for i in np.flatnonzero(term).tolist():
                self.pending.setdefault(i, {})["arrived"] = True
            stuck &= ~term  # parking, not stuck; but one that may not park here is stuck
        if not stuck.any():
            return
        area = self.cfg.world.area_radius
        out_ev = self._out[2]
        for i in np.flatnonzero(stuck).tolist():
            self.stuck_count[i] += 1
            self.counters.stuck += 1
            jitter = float(self.rng_tie.uniform(-math.pi / 2, math.pi / 2))
            base = float(prox.away[i]) if prox.in_collision[i] else float(self.rng_tie.uniform(-math.pi, math.pi))
            self.escape_heading[i] = base + jitter
            self.escape_until[i] = t + self.escape_ticks
            self.best_tick[i] = t + self.escape_ticks
            self.best_d[i] = np.inf
            giveup = self.stuck_count[i] >= self.cfg.nav.stuck_give_up
            resolution = "escape"
            crowd = 2 * area if self.stuck_count[i] < self.cfg.nav.stuck_give_up else 3 * area
            if self.reach[i] >= area and dgoal[i] <= crowd:
                resolution = "arrived_crowded"  # a crowd at a sink, dock or exchange point
            elif giveup and self.state[i] == State.EXPLORE:
                resolution = "arrived_near" if dgoal[i] <= area else "gave_up_cell"
            out_ev.append(Event("stuck", i, (("state", State(self.state[i]).name.lower()),
                                             ("count", int(self.stuck_count[i])),
                                             ("goal_dist", float(dgoal[i])),
                                             ("resolution", resolution))))
            if resolution.startswith("arrived"):
                self.pending.setdefault(i, {})["arrived"] = True
            elif resolution == "gave_up_cell":
                self.pending.setdefault(i, {})["giveup"] = True

    # ---------------------------------------------------------------- end
    def _check_end(self, t: int, out_ev: list[Event]) -> None:
        outcome = ""
        if not self.alive.any():
            outcome = "all_dead"
        elif (self.cells.all_visited() and self.buffer_n.sum() == 0
              and bool(np.all(self.parked[self.alive]))):
            outcome = "completed"
        elif t + 1 >= self.max_ticks:
            outcome = "timeout"
        if outcome:
            self.done = True
            self.outcome = outcome
            self.end_tick = t
            out_ev.append(Event("run_end", -1, (("outcome", outcome), ("tick", t),
                                                ("time", t * self.dt))))


def run(cfg: Config) -> Iterator[TickOutput]:
    """Run a resolved config to its end, yielding each tick's output. The seed is cfg.run.seed."""
    return Simulation(cfg).run()
