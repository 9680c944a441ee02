"""The tick loop: sense all, decide (woken robots, in id order), act, step physics.

Every change to a robot goes one way: the pure FSM (`fsm.decide`, `fsm.kill`, `fsm.hand_over`)
returns its new memory and the effects on the world; `_apply` carries the effects out and
`_commit` stores the memory and derives the kernels' arrays from it (sim/robots.py).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from swarmlog.sim.config import Config, comm_range, energy_capacity, timeout_seconds
from swarmlog.sim.controllers.thesis import dispatch as fsm
from swarmlog.sim.controllers.thesis.dispatch import Effects, FsmParams, Mem, Obs
from swarmlog.sim.controllers.thesis.memory import Points
from swarmlog.sim.core.progress import ProgressMonitor, ticks_of
from swarmlog.sim.core.robots import RobotArrays
from swarmlog.sim.core.types import (
    Event,
    Message,
    MessageRecord,
    Msg,
    State,
    TickOutput,
    Transition,
    lookup,
)
from swarmlog.sim.kernels import motion as kernels
from swarmlog.sim.world.arena import World, build_world
from swarmlog.sim.world.cells import CellTable, HomeSlots
from swarmlog.sim.world.physics import Physics
from swarmlog.sim.world.radio import Radio
from swarmlog.sim.world.sensing import ProximitySensors

N_STATES = len(State)
_PERSIST_ADDRESSED = frozenset({Msg.AVAILABLE_RESPONSE, Msg.RELAY_ACCEPT, Msg.RELAY_CONFIRM,
                                Msg.RELAY_DECLINE, Msg.RELAY_WITHDRAW, Msg.RELAY_RELEASE,
                                Msg.ENERGY_OFFER, Msg.ENERGY_ACCEPT, Msg.ENERGY_RELEASE})
_DISPATCH, _SENSE = int(State.DISPATCH), int(State.SENSE)
_CHECKED = np.zeros(N_STATES, dtype=bool)
_CHECKED[[s.value for s in fsm.MOVING_CHECKED]] = True


class Deposit(NamedTuple):
    """One unit uploaded to the shared server at a sink."""

    cell: int
    colour: int
    robot: int
    role: str  # gatherer / relayer
    tick: int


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
    energy_given: float = 0.0  # by energy robots (Task C)

    @property
    def deposits(self) -> dict[str, int]:
        """Units deposited at the sink by role."""
        g, r = self.deposits_by_robot.sum(axis=0).tolist()
        return {"gatherer": int(g), "relayer": int(r)}


@dataclass
class Notes:
    """What the world tells a robot at its next decision (set in one tick, read when it next
    decides, which may be the next tick)."""

    arrived: bool = False  # the progress monitor counts its goal as reached
    giveup: bool = False  # give up the cell it is exploring
    handoff: str = ""  # "ok" / "failed" (gatherer), "in" (relayer)
    handoff_units: tuple[tuple[int, int], ...] = ()
    make_way: tuple[float, float] | None = None  # parked: a stuck robot next to it is here
    charged: bool = False  # an energy robot has topped its battery up


_NO_NOTES = Notes()
_NO_FIELD = np.zeros(0)


@dataclass
class Tick:
    """One tick's scratch: the records it emits, in order."""

    t: int
    transitions: list[Transition] = field(default_factory=list)
    messages: list[MessageRecord] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)


def fsm_params(cfg: Config) -> FsmParams:
    dt, ch = cfg.run.dt, cfg.chargers
    return FsmParams(
        capacity=energy_capacity(cfg), lam=cfg.energy.lambda_, margin=cfg.energy.margin,
        reserve=cfg.energy.reserve, buffer_capacity=cfg.robots.buffer_capacity,
        sinks=Points(tuple(p) for p in cfg.world.sinks), docks=Points(tuple(p) for p in cfg.world.docks),
        xps=Points(tuple(p) for p in cfg.world.exchange_points), strategy=int(cfg.task.strategy),
        far_threshold=float(cfg.task.far_threshold), area_radius=cfg.world.area_radius,
        reach=cfg.nav.reach, term_reach=cfg.terminate.reach, side=float(cfg.arena.side),
        keepout=cfg.robots.slot_keepout,
        timeout_ticks=ticks_of(timeout_seconds(cfg), dt), sense_ticks=ticks_of(cfg.task.sense_time, dt),
        transfer_ticks=ticks_of(cfg.task.transfer_time, dt), transfer_range=cfg.task.transfer_range,
        rendezvous_ticks=ticks_of(cfg.task.rendezvous_timeout, dt),
        confirm_ticks=ticks_of(cfg.task.confirm_timeout, dt),
        standby_ticks=ticks_of(cfg.task.standby, dt), idle_ticks=max(1, ticks_of(cfg.task.idle_recheck, dt)),
        charge_ticks=ticks_of(cfg.energy.charge_time, dt),
        multi_collect=cfg.task.multi_collect, exchange_dynamic=cfg.task.exchange == "dynamic",
        exchange_fraction=cfg.task.exchange_fraction,
        chargers=ch.count, chargers_dynamic=ch.mode == "dynamic", sections=sections(cfg),
        store_capacity=ch.store * energy_capacity(cfg), refill_below=ch.refill_below,
        energy_rate=ch.rate, energy_range=ch.range, energy_wait_ticks=ticks_of(ch.wait, dt),
        energy_serve_ticks=ticks_of(ch.serve_timeout, dt), dt=dt,
    )


def sections(cfg: Config) -> tuple:
    """Energy robots' sections: the arena in chargers.count strips west to east, each
    patrolled along its middle between 30% and 80% of the side (clear of the stations)."""
    k, side = cfg.chargers.count, float(cfg.arena.side)
    return tuple(((side * (j + 0.5) / k, side * 0.3), (side * (j + 0.5) / k, side * 0.8))
                 for j in range(k))


class Simulation:
    """One run. `step()` advances one control tick and returns what happened in it."""

    def __init__(self, cfg: Config):
        self.cfg = cfg
        seeds = np.random.SeedSequence(cfg.run.seed).spawn(4)
        rng_world, rng_comm, rng_tie, _rng_faults = (np.random.default_rng(s) for s in seeds)
        self.world: World = build_world(cfg, rng_world)
        self.params = fsm_params(cfg)
        self.cells = CellTable(self.world)
        self.home = HomeSlots(self.world.home_slots, cfg.robots.slot_spacing, self.world.home_tile,
                              cfg.arena.tile)
        self.n = n = cfg.robots.count
        self.dt = cfg.run.dt
        self.physics = Physics(self.world.slots, self.world.side, cfg.robots.radius, self.dt,
                               cfg.run.physics_substeps)
        self.sensors = ProximitySensors(cfg.sensors.proximity_count, cfg.sensors.proximity_range,
                                        cfg.robots.radius, self.world.side,
                                        cfg.nav.front_half_angle)
        self.radio = Radio(n, comm_range(cfg), cfg.comm.hop_limit, cfg.comm.loss, rng_comm,
                           self.world.side, max(1, ticks_of(cfg.comm.persist_period, self.dt)))
        self.persist = cfg.comm.persist
        self.mems = [Mem(id=i, slot=(float(s[0]), float(s[1])), reach=cfg.nav.reach)
                     for i, s in enumerate(self.world.slots)]
        # energy robots (Task C): who serves each section, -1 nobody; fixed: the last robots
        self.section_of = np.full(cfg.chargers.count, -1, np.int64)
        if cfg.chargers.mode == "fixed":
            for j in range(cfg.chargers.count):
                i = n - cfg.chargers.count + j
                self.mems[i] = fsm.replace(self.mems[i], section=j,
                                           store=self.params.store_capacity)
                self.section_of[j] = i
        self.robots = RobotArrays.create(n, cfg.nav.reach)
        self.monitor = ProgressMonitor(cfg, n, self.world.stations, rng_tie)
        cap = self.params.capacity
        # physical state the world owns (the FSM reads it through Obs)
        self.battery = np.full(n, cap, dtype=np.float64)
        self.alive = np.ones(n, dtype=bool)
        self.drain = np.ones(n)  # fault: battery drain factor
        self.can_hear = np.ones(n, dtype=bool)  # fault: mute
        self.notes: dict[int, Notes] = {}
        self.deposited: list[Deposit] = []  # the shared server's table
        self.tick = 0
        self.done = False
        self.outcome = ""
        self.end_tick = -1
        self.max_ticks = ticks_of(cfg.run.time_limit, self.dt)
        self._pos32_prev: np.ndarray | None = None
        self._theta32_prev: np.ndarray | None = None
        self.sense_cost = cfg.energy.sensing * self.dt  # per tick spent sensing
        self.counters = Counters(distance=np.zeros(n), state_ticks=np.zeros((n, N_STATES), np.int64),
                                 deposits_by_robot=np.zeros((n, 2), np.int64),
                                 recharges=np.zeros(n, np.int64), min_battery=np.full(n, cap))
        self.vmax = cfg.robots.max_speed
        self.w_turn = cfg.nav.turn_speed * 2 * self.vmax / cfg.robots.wheel_base
        self.faults = sorted(cfg.faults, key=lambda f: (f.start, f.robot))
        self._faults_applied = 0
        # recovery.enabled: (tick the lease lapses, holder, its units) of robots that died
        self.recovery = cfg.recovery.enabled
        self.lease_ticks = ticks_of(cfg.recovery.lease, self.dt)
        self.lapsing: list[tuple[int, int, tuple[tuple[int, int], ...]]] = []

    @property
    def state(self) -> np.ndarray:
        """Every robot's State code (int64)."""
        return self.robots.state

    # ---------------------------------------------------------------- the tick
    def step(self) -> TickOutput:
        if self.done:
            raise RuntimeError("the run has ended")
        tk = Tick(self.tick)
        pos, theta = self.physics.read()
        pos32 = pos.astype(np.float32)
        self._apply_faults(tk)
        if self.lapsing:
            self._notice_losses(tk)
        self._odometry(pos32.astype(np.float64), theta.astype(np.float32).astype(np.float64), tk)
        inbox = self._radio(pos, tk)
        for i, o in self._observations(pos, inbox):
            mem, fx = fsm.decide(self.mems[i], o, self.params)
            self._apply(i, mem, fx, pos, tk)
        kernels.count_states(self.counters.state_ticks, self.robots.state)
        r = self.robots
        arrays = dict(x=pos32[:, 0].copy(), y=pos32[:, 1].copy(), theta=theta.astype(np.float32),
                      battery=self.battery.astype(np.float32), buffer=r.buffer_n.astype(np.uint16),
                      state=r.state.astype(np.uint8))
        self._check_end(tk)
        if not self.done:
            self._act(tk, pos, theta)
        self.tick += 1
        return TickOutput(tick=tk.t, **arrays, transitions=tuple(tk.transitions),
                          messages=tuple(tk.messages), events=tuple(tk.events))

    def run(self) -> Iterator[TickOutput]:
        while not self.done:
            yield self.step()

    def _odometry(self, p64: np.ndarray, th64: np.ndarray, tk: Tick) -> None:
        """Distance moved, angle turned and battery drained since the last tick (from the poses
        the log holds); robots whose battery ran out die."""
        first = self._pos32_prev is None
        c = self.counters
        empty = kernels.odometry(p64, p64 if first else self._pos32_prev, th64,
                                 th64 if first else self._theta32_prev, self.robots.state == _SENSE,
                                 self.battery, self.alive, self.drain, self.params.lam,
                                 self.cfg.energy.per_radian, self.sense_cost, c.distance,
                                 c.min_battery, first)
        self._pos32_prev, self._theta32_prev = p64, th64
        if not empty:
            return
        for i in np.flatnonzero(self.alive & (self.battery <= 0.0)).tolist():
            self.battery[i] = 0.0
            if self.recovery and self.mems[i].buffer:
                self.lapsing.append((tk.t + self.lease_ticks, i, self.mems[i].buffer))
            mem, fx = fsm.kill(self.mems[i], tk.t)
            self._apply(i, mem, fx, p64, tk)
            self.alive[i] = False
            c.dead += 1
            c.units_lost += sum(1 for e in fx.events if e.kind == "data_lost")
            c.min_battery[i] = 0.0

    def _radio(self, pos: np.ndarray, tk: Tick) -> dict[int, list[Message]]:
        """One hop for every message in flight; returns each robot's deliveries."""
        inbox: dict[int, list[Message]] = {}
        if self.radio.active:
            deliveries, recs = self.radio.step(pos, self.can_hear & self.alive, tk.t)
            tk.messages.extend(recs)
            for r, m in deliveries:
                inbox.setdefault(r, []).append(m)
        return inbox

    def _observations(self, pos: np.ndarray, inbox: dict[int, list[Message]]) -> Iterator[tuple[int, Obs]]:
        """The robots that must decide this tick, in id order, with what they observe."""
        r, p, t = self.robots, self.params, self.tick
        r.steer_followers(pos, self.cfg.robots.radius)
        _, arrived, low, wake = kernels.wake_scan(
            pos, r.goal, r.has_goal, self.alive, r.reach, r.tail, self.battery,
            _CHECKED, r.state, r.wake_at, t, p.lam, p.margin, p.reserve, _DISPATCH, p.capacity)
        pd: dict[int, float] = {}
        if r.want_partner.any():
            wp = np.flatnonzero(r.want_partner)
            q = r.partner[wp]
            d = np.hypot(pos[q, 0] - pos[wp, 0], pos[q, 1] - pos[wp, 1])
            pd = dict(zip(wp.tolist(), d.tolist(), strict=True))
            wake[wp[d <= p.transfer_range]] = True
        if self.cells.free_count() > 0 and t % 10 == 0:
            wake |= r.parked
        wake &= self.alive
        woken = np.flatnonzero(wake).tolist()
        if inbox or self.notes:
            woken = sorted(set(woken) | set(inbox) | set(self.notes))
        free_section, active = -1, 0
        if len(self.section_of):
            free = np.flatnonzero(self.section_of < 0)
            free_section = int(free[0]) if len(free) else -1
            active = len(self.section_of) - len(free)
        for i in woken:
            if not self.alive[i]:
                self.notes.pop(i, None)
                continue
            note = self.notes.pop(i, _NO_NOTES)
            yield i, Obs(tick=t, x=float(pos[i, 0]), y=float(pos[i, 1]),
                         battery=float(self.battery[i]), cells=self.cells, home=self.home,
                         arrived=bool(arrived[i]) or note.arrived, battery_low=bool(low[i]),
                         inbox=tuple(inbox.get(i, ())), partner_dist=pd.get(i, math.inf),
                         handoff=note.handoff, handoff_units=note.handoff_units,
                         stuck_giveup=note.giveup, make_way=note.make_way, charged=note.charged,
                         free_section=free_section, chargers_active=active)

    # ---------------------------------------------------------------- effects
    def _note(self, i: int) -> Notes:
        note = self.notes.get(i)
        if note is None:
            note = self.notes[i] = Notes()
        return note

    def _apply(self, i: int, mem: Mem, fx: Effects, pos: np.ndarray, tk: Tick) -> None:
        """Carry out robot i's effects on the world, in order, then commit its memory."""
        t = tk.t
        for src, dst, cause in fx.transitions:
            tk.transitions.append(Transition(i, src, dst, cause))
        self._cell_effects(i, fx, tk)
        tk.events.extend(fx.events)
        if fx.deposit:
            role = fx.deposit_role
            for colour, cell in fx.deposit:
                self.deposited.append(Deposit(cell, colour, i, role, t))
            self.counters.deposits_by_robot[i, 0 if role == "gatherer" else 1] += len(fx.deposit)
            tk.events.append(Event("deposit", i, (("role", role), ("units", len(fx.deposit)),
                                                  ("cells", ",".join(str(c) for _, c in fx.deposit)))))
        if fx.recharge:
            tk.events.append(Event("recharge", i, (("battery_before", float(self.battery[i])),)))
            self.battery[i] = self.params.capacity
            self.counters.recharges[i] += 1
        if fx.retire:
            self.radio.retire(i, Msg.RELAY_REQUEST)
        if fx.section_release >= 0:
            self.section_of[fx.section_release] = -1
        if fx.section_claim >= 0:
            self.section_of[fx.section_claim] = i
        if fx.give is not None:
            self._give_energy(i, *fx.give, pos, tk)
        for type_, addressee, payload in fx.send:
            tk.messages.append(self.radio.send(type_, i, addressee, t, payload,
                                               transmit=bool(self.can_hear[i]),
                                               until=self._persist_until(type_, payload, t)))
            self.counters.messages_sent += 1
        self._commit(i, mem)
        if fx.handoff >= 0:
            self._hand_over(i, fx.handoff, pos, tk)

    def _give_energy(self, i: int, client: int, amount: float, pos: np.ndarray, tk: Tick) -> None:
        """Energy robot i tops client's battery up (no more than fits); both hear of it."""
        if not self.alive[client]:
            return
        moved = float(min(amount, self.params.capacity - self.battery[client]))
        self.battery[client] += moved
        self.counters.energy_given += moved
        tk.events.append(Event("energy_transferred", i, (
            ("to", client), ("energy", moved), ("x", float(pos[i, 0])), ("y", float(pos[i, 1])),
            ("to_x", float(pos[client, 0])), ("to_y", float(pos[client, 1])))))
        self._note(client).charged = True

    def _persist_until(self, type_: Msg, payload: tuple, t: int) -> int:
        """With comm.persist, relay-protocol messages stay in the swarm (virtual stigmergy): an
        open request until its slot closes, an addressed one until its addressee has it or the
        confirmation window has passed. -1: an ordinary message."""
        if not self.persist:
            return -1
        if type_ == Msg.RELAY_REQUEST:
            return int(lookup(payload, "closes", -1))
        if type_ == Msg.ENERGY_REQUEST:
            return int(lookup(payload, "until", -1))
        if type_ in _PERSIST_ADDRESSED:
            return t + self.params.confirm_ticks
        return -1

    def _cell_effects(self, i: int, fx: Effects, tk: Tick) -> None:
        cells = self.cells
        if fx.release >= 0:
            cells.release(fx.release)
            tk.events.append(Event("cell_released", i, (("cell", fx.release),)))
        if fx.claim >= 0:
            cells.claim(fx.claim)
            tk.events.append(Event("cell_claimed", i, (("cell", fx.claim),)))
        if fx.visit >= 0:
            cells.visit(fx.visit)
            tk.events.append(Event("cell_visited", i, (("cell", fx.visit),)))
        if fx.take_blob >= 0:
            cells.take_blob(fx.take_blob)
            self.counters.units_sensed += 1
        if fx.home_release >= 0:
            self.home.release(fx.home_release)
        if fx.home_claim >= 0:
            self.home.claim(fx.home_claim)

    def _commit(self, i: int, mem: Mem) -> None:
        """Store robot i's new memory; its arrays follow from it. A new goal or state restarts
        its progress tracking."""
        old = self.mems[i]
        self.mems[i] = mem
        self.robots.derive(i, mem)
        if mem.goal != old.goal or mem.state != old.state:
            self.monitor.reset(i, self.tick)

    def _hand_over(self, g: int, r: int, pos: np.ndarray, tk: Tick) -> None:
        """Gatherer g's data moves to relayer r in one step (never in two buffers, never in
        none), if r is still its relayer and within range; both hear the result."""
        mr = self.mems[r]
        d = float(np.hypot(*(pos[g] - pos[r])))
        if (self.alive[r] and mr.state == State.TO_EXCHANGE and mr.partner == g
                and d <= self.params.transfer_range + 0.1):
            giver, taker, units = fsm.hand_over(self.mems[g], mr)
            self._commit(g, giver)
            self._commit(r, taker)
            tk.events.append(Event("data_transferred", g, (("to", r), ("units", len(units)))))
            self._note(g).handoff = "ok"
            note = self._note(r)
            note.handoff, note.handoff_units = "in", units
        else:
            tk.events.append(Event("handoff_failed", g, (("to", r),)))
            self._note(g).handoff = "failed"

    def _notice_losses(self, tk: Tick) -> None:
        """recovery.enabled: a robot refreshes its entries in the shared table (the units it
        holds, written when it sensed or received them) while it lives; once a dead robot's
        lease lapses, the swarm reads its units as lost and their cells are visited again."""
        while self.lapsing and self.lapsing[0][0] <= tk.t:
            _, holder, units = self.lapsing.pop(0)
            for colour, cell in units:
                self.cells.revisit(cell, colour)
                tk.events.append(Event("loss_noticed", holder, (("cell", cell), ("colour", colour))))

    def _apply_faults(self, tk: Tick) -> None:
        while self._faults_applied < len(self.faults):
            f = self.faults[self._faults_applied]
            if ticks_of(f.start, self.dt) > tk.t:
                break
            if f.kind == "mute":
                self.can_hear[f.robot] = False
            else:
                self.drain[f.robot] = f.factor
            tk.events.append(Event("fault", f.robot, (("kind", f.kind), ("factor", f.factor))))
            self._faults_applied += 1

    # ---------------------------------------------------------------- motion
    def _act(self, tk: Tick, pos: np.ndarray, theta: np.ndarray) -> None:
        nav, r, m = self.cfg.nav, self.robots, self.monitor
        prox = self.sensors.sense(pos, theta)
        sensing = r.state == _SENSE
        field = _NO_FIELD
        if nav.mode == "field":
            field, _ = kernels.field_headings(pos, r.goal, r.has_goal, self.cfg.robots.radius,
                                              nav.field_range, self.world.side,
                                              nav.field_repulsion, nav.field_tangent)
        dgoal = kernels.control(
            pos, theta, r.goal, r.has_goal, self.alive, m.escape_until, m.escape_heading,
            sensing, prox.front, prox.angle_sum, field, m.blocked_turn, tk.t, self.dt, self.vmax, self.w_turn,
            self.cfg.robots.wheel_base, nav.turn_threshold, nav.k_heading, self.physics.velocities)
        v = m.check(tk.t, pos, dgoal, prox, r, self.alive)
        for i in v.arrived:
            self._note(i).arrived = True
        for i in v.giveup:
            self._note(i).giveup = True
        for j, where in v.make_way:
            self._note(j).make_way = where
        tk.events.extend(v.events)
        self.counters.stuck += len(v.events)
        self.physics.apply_velocities()
        self.physics.step()

    # ---------------------------------------------------------------- end
    def _check_end(self, tk: Tick) -> None:
        outcome = ""
        if not self.alive.any():
            outcome = "all_dead"
        elif (self.cells.all_visited() and self.robots.buffer_n.sum() == 0
              and bool(np.all(self.robots.parked[self.alive]))):
            outcome = "completed"
        elif tk.t + 1 >= self.max_ticks:
            outcome = "timeout"
        if outcome:
            self.done = True
            self.outcome = outcome
            self.end_tick = tk.t
            tk.events.append(Event("run_end", -1, (("outcome", outcome), ("tick", tk.t),
                                                   ("time", tk.t * self.dt))))


def run(cfg: Config) -> Iterator[TickOutput]:
    """Run a resolved config to its end, yielding each tick's output. The seed is cfg.run.seed."""
    return Simulation(cfg).run()
