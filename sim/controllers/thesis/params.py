"""The thesis controller's parameters, from a resolved config."""

from __future__ import annotations

from swarmlog.sim.config import Config
from swarmlog.sim.controllers.thesis.memory import FsmParams, Points
from swarmlog.sim.core.progress import ticks_of


def fsm_params(cfg: Config) -> FsmParams:
    dt, ch, d = cfg.run.dt, cfg.chargers, cfg.derived
    return FsmParams(
        capacity=d.energy_capacity, lam=cfg.energy.lambda_, margin=cfg.energy.margin,
        reserve=cfg.energy.reserve, buffer_capacity=cfg.robots.buffer_capacity,
        sinks=Points(tuple(p) for p in cfg.world.sinks), docks=Points(tuple(p) for p in cfg.world.docks),
        xps=Points(tuple(p) for p in cfg.world.exchange_points), strategy=int(cfg.task.strategy),
        far_threshold=float(cfg.task.far_threshold), area_radius=cfg.world.area_radius,
        reach=cfg.nav.reach, term_reach=cfg.terminate.reach, side=float(cfg.arena.side),
        keepout=cfg.robots.slot_keepout,
        timeout_ticks=ticks_of(d.timeout_s, dt), sense_ticks=ticks_of(cfg.task.sense_time, dt),
        transfer_ticks=ticks_of(cfg.task.transfer_time, dt), transfer_range=cfg.task.transfer_range,
        rendezvous_ticks=ticks_of(cfg.task.rendezvous_timeout, dt),
        confirm_ticks=ticks_of(cfg.task.confirm_timeout, dt),
        standby_ticks=ticks_of(cfg.task.standby, dt), idle_ticks=max(1, ticks_of(cfg.task.idle_recheck, dt)),
        charge_ticks=ticks_of(cfg.energy.charge_time, dt),
        multi_collect=cfg.task.multi_collect, answer_one=cfg.task.answer == "one",
        exchange_dynamic=cfg.task.exchange == "dynamic",
        exchange_fraction=cfg.task.exchange_fraction,
        chargers=ch.count, chargers_dynamic=ch.mode == "dynamic", sections=sections(cfg),
        store_capacity=ch.store * d.energy_capacity, refill_below=ch.refill_below,
        energy_rate=ch.rate, energy_range=ch.range, energy_wait_ticks=ticks_of(ch.wait, dt),
        energy_serve_ticks=ticks_of(ch.serve_timeout, dt), dt=dt, robots=cfg.robots.count,
        persist=cfg.comm.persist, seed=cfg.run.seed, thresholds=None,
    )


def sections(cfg: Config) -> tuple:
    """Energy robots' sections: the arena in chargers.count strips west to east, each
    patrolled along its middle between 30% and 80% of the side (clear of the stations)."""
    k, side = cfg.chargers.count, float(cfg.arena.side)
    return tuple(((side * (j + 0.5) / k, side * 0.3), (side * (j + 0.5) / k, side * 0.8))
                 for j in range(k))
