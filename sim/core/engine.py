"""The tick loop: sense all, decide (woken robots, in id order), act, step physics.

The engine knows a controller only through its seam (core/controller.py): every change to a
robot goes one way, the controller's pure `decide` (or `kill`, or `hand_over`) returning its new
memory and the effects on the world; `_apply` (core/apply.py) carries the effects out and
`_commit` stores the memory and derives the kernels' arrays from its view (core/robots.py).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from swarmlog.numba_setup import bind
from swarmlog.sim.config import Config
from swarmlog.sim.core.apply import Applying, Deposit, Notes  # noqa: F401 - Deposit: the server's rows
from swarmlog.sim.core.controller import Controller, load_controller
from swarmlog.sim.core.observe import Observing
from swarmlog.sim.core.progress import ProgressMonitor, ticks_of
from swarmlog.sim.core.robots import RobotArrays
from swarmlog.sim.core.types import Event, Tick, TickOutput
from swarmlog.sim.kernels import lanes as ln
from swarmlog.sim.kernels import ledger
from swarmlog.sim.kernels import motion as kernels
from swarmlog.sim.kernels.lanes import Lanes
from swarmlog.sim.world.arena import World, build_world
from swarmlog.sim.world.cells import CellTable, HomeSlots
from swarmlog.sim.world.physics import Physics
from swarmlog.sim.world.radio import Radio
from swarmlog.sim.world.sensing import Proximity, ProximitySensors

_empty, _F32, _U16, _U8 = np.empty, np.float32, np.uint16, np.uint8  # (the tick's outputs)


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


class Simulation(Observing, Applying):
    """One run. `step()` advances one control tick and returns what happened in it. The
    controller is the one the config names (cfg.controller) unless another is given."""

    def __init__(self, cfg: Config, controller: Controller | None = None):
        self.cfg = cfg
        # one seed, four streams: world, radio, tie-breaking, faults (kept, though unused,
        # so that the first three stay what a seed has always drawn)
        rng_world, rng_comm, rng_tie, _ = (np.random.default_rng(s)
                                           for s in np.random.SeedSequence(cfg.run.seed).spawn(4))
        self.world: World = build_world(cfg, rng_world)
        self.controller = ctrl = controller or load_controller(cfg.controller)
        self.vocabulary = ctrl.vocabulary
        self.params = ctrl.params(cfg, self.world)
        self._build(cfg, rng_comm, rng_tie)

    def _build(self, cfg: Config, rng_comm, rng_tie) -> None:
        """The world's services and the robots' state."""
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
        self.radio = Radio(n, cfg.derived.comm_range, cfg.comm.hop_limit, cfg.comm.loss, rng_comm,
                           self.world.side, max(1, ticks_of(cfg.comm.persist_period, self.dt)))
        self.persist = cfg.comm.persist
        self.transfer_range = cfg.task.transfer_range
        self.mems = [self.controller.initial(i, s, self.params) for i, s in enumerate(self.world.slots)]
        self.views = [self.controller.view(m) for m in self.mems]
        # energy robots (Task C): who serves each section, -1 nobody
        self.section_of = np.full(cfg.chargers.count, -1, np.int64)
        for i, v in enumerate(self.views):
            if v.section >= 0:
                self.section_of[v.section] = i
        self.capacity = cfg.derived.energy_capacity
        self._rows(cfg, rng_tie)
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
        self.vmax = cfg.robots.max_speed
        self.w_turn = cfg.nav.turn_speed * 2 * self.vmax / cfg.robots.wheel_base
        self._bind_kernels()
        self.faults = sorted(cfg.faults, key=lambda f: (f.start, f.robot))
        self._faults_applied = 0
        # recovery.enabled: (tick the lease lapses, holder, its units) of robots that died
        self.recovery = cfg.recovery.enabled
        self.lease_ticks = ticks_of(cfg.recovery.lease, self.dt)
        self.lapsing: list[tuple[int, int, tuple[tuple[int, int], ...]]] = []

    def _rows(self, cfg: Config, rng_tie) -> None:
        """The per-robot arrays, rows of a few blocks (kernels/lanes.py): the engine's (the
        physical state the world owns, which the FSM reads through Obs, and the faults'), its
        robots', its monitor's and its counters'; and the states' flags."""
        n, cap = self.n, self.capacity
        self.lanes = lanes = Lanes(n, self.vocabulary.masks)
        F, B = lanes.f, lanes.b
        self.robots = RobotArrays.create(n, cfg.nav.reach, lanes)
        self._outputs(lanes)
        self.battery, self.alive = F[ln.F_BATTERY], B[ln.B_ALIVE]
        self.drain, self.can_hear = F[ln.F_DRAIN], B[ln.B_CAN_HEAR]  # faults: drain factor, mute
        self.battery[:] = cap
        self.alive[:] = self.can_hear[:] = True
        self.drain[:] = 1.0
        self.monitor = ProgressMonitor(cfg, n, self.world.stations, rng_tie, self.vocabulary,
                                       self.robots, lanes, self._prox)
        self.counters = Counters(distance=F[ln.F_DISTANCE],
                                 state_ticks=np.zeros((n, len(self.vocabulary.states)), np.int64),
                                 deposits_by_robot=np.zeros((n, 2), np.int64),
                                 recharges=np.zeros(n, np.int64), min_battery=F[ln.F_MIN_BATTERY])
        self.counters.min_battery[:] = cap

    def _bind_kernels(self) -> None:
        """The arguments of the per-tick kernels that never change (parameters, and the arrays
        the engine keeps and writes in place), gathered once: a tick passes them on as tuples
        (steering's arguments read off five objects cost more than its call at N = 20). The
        per-robot arrays go as the lanes' blocks (kernels/lanes.py), of which they are rows:
        so these arrays are written in place, never rebound (`sim.battery[:] = ...`, not
        `sim.battery = ...`)."""
        cfg, r, s = self.cfg, self.robots, self.sensors
        nav, e = cfg.nav, cfg.energy
        field_on = nav.mode == "field"
        blocks = self.lanes.blocks
        self._steer_args = (
            (s.radius, s.range, s.side, s.n_sensors, s.front_half_angle, field_on,
             nav.field_range, nav.field_repulsion, nav.field_tangent,
             *kernels.steer_grid(self.n, s.side, s.radius, s.range, field_on, nav.field_range),
             r.goal, *blocks),
            (self.dt, self.vmax, self.w_turn, cfg.robots.wheel_base, nav.turn_threshold,
             nav.k_heading, self.physics.velocities))
        self._wake_args = ((r.goal, *blocks),
                           (e.lambda_, e.margin, e.reserve, self.capacity, self.transfer_range))
        # (what the observations read of each robot that decides, as memoryviews: observe.py)
        self._woke_mv = tuple(memoryview(a) for a in (*self._woke, self.battery, self.alive))
        # each per-tick kernel's compiled code, bound at its first call (numba_setup.bind: every
        # call passes what the first did: the arrays bound here, the poses of physics.read, of
        # one dtype and layout every tick, and scalars of one kind)
        self._k_poses = self._k_odometry = self._k_wake = self._k_tally = self._k_steer = None
        self._odometry_args = (*blocks, e.lambda_, e.per_radian, self.sense_cost)
        self._tally_args = (self.counters.state_ticks, *blocks[:3])

    def _outputs(self, lanes: Lanes) -> None:
        """The compiled passes' outputs, kept and written in place (no kernel hands back an
        array: ledger.poses says why): float64 of the logged poses, two by turns (odometry
        keeps the last tick's); and rows of the lanes: what steering senses and the distance
        to goal; who arrived, runs low, sees its partner; the ids the wake scan woke. The
        logged arrays are the exception, new each tick (`step` makes them): the tick's output
        keeps them."""
        n, F, B, Z = self.n, lanes.f, lanes.b, lanes.i
        self._poses64 = [(np.empty((n, 2)), np.empty(n)) for _ in range(2)]
        self._prox = Proximity(B[ln.B_IN_COLLISION], B[ln.B_FRONT], F[ln.F_ANGLE_SUM],
                               F[ln.F_AWAY])
        self._woke = (B[ln.B_ARRIVED], B[ln.B_LOW], F[ln.F_PARTNER_D])
        self._woken_ids = Z[ln.Z_WOKEN]  # the wake scan's woken ids, woken[:k]

    @property
    def state(self) -> np.ndarray:
        """Every robot's state code (int64; the controller's vocabulary names them)."""
        return self.robots.state

    # ---------------------------------------------------------------- the tick
    def step(self) -> TickOutput:
        if self.done:
            raise RuntimeError("the run has ended")
        tk = Tick(self.tick)
        pos, theta = self.physics.read()
        p64, th64 = self._poses64[self.tick % 2]
        n = self.n
        logged = _empty((3, n), _F32)  # (new each tick: _outputs)
        a = (pos, theta, p64, th64, logged)
        (self._k_poses or bind(self, "_k_poses", ledger.poses, a))(*a)
        self._apply_faults(tk)
        if self.lapsing:
            self._notice_losses(tk)
        self._odometry(p64, th64, tk)
        inbox = self._radio(pos, tk)
        for i, o in self._observations(pos, inbox):
            mem, fx = self.controller.decide(self.mems[i], o, self.params)
            self._apply(i, mem, fx, pos, tk)
        battery32, buffer16, state8 = _empty(n, _F32), _empty(n, _U16), _empty(n, _U8)
        a = (*self._tally_args, battery32, buffer16, state8)
        settled = (self._k_tally or bind(self, "_k_tally", ledger.tally, a))(*a)
        self._check_end(tk, settled)
        if not self.done:
            self._act(tk, pos, theta)
        self.tick += 1
        return TickOutput.of(tick=tk.t, x=logged[0], y=logged[1], theta=logged[2],
                             battery=battery32, buffer=buffer16, state=state8,
                             transitions=tuple(tk.transitions), messages=tuple(tk.messages),
                             events=tuple(tk.events))

    def run(self) -> Iterator[TickOutput]:
        while not self.done:
            yield self.step()

    def _act(self, tk: Tick, pos: np.ndarray, theta: np.ndarray) -> None:
        before, after = self._steer_args
        a = (pos, theta, *before, tk.t, *after)
        (self._k_steer or bind(self, "_k_steer", kernels.steer, a))(*a)
        v = self.monitor.check(tk.t, pos)
        if v is not None:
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
    def _check_end(self, tk: Tick, settled: bool) -> None:
        """The run's end, if this tick is it; `settled` (ledger.tally): no unit held, every
        living robot parked."""
        outcome = ""
        if self.counters.dead == self.n:  # the one way to die: the battery ran out (_odometry)
            outcome = "all_dead"
        elif self.cells.all_visited() and settled:
            outcome = "completed"
        elif tk.t + 1 >= self.max_ticks:
            outcome = "timeout"
        if outcome:
            self.done = True
            self.outcome = outcome
            self.end_tick = tk.t
            tk.events.append(Event("run_end", -1, (("outcome", outcome), ("tick", tk.t),
                                                   ("time", tk.t * self.dt))))

