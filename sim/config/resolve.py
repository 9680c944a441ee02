"""A scenario resolved: the scaled world tiled, every derived value filled, the world checked."""

from __future__ import annotations

import math

from swarmlog.sim.config.files import defaults
from swarmlog.sim.config.models import (
    ENERGY_LEVELS,
    MAX_CELLS,
    MAX_TICKS,
    STRATEGY_NAMES,
    Config,
    ConfigError,
    Derived,
)

ROBOTS_PER_TILE = 20  # the thesis default's swarm on the thesis arena


def _default_side(cfg: Config) -> float:
    if cfg.arena.side is not None:
        return cfg.arena.side
    raise ConfigError("arena.side: needed unless arena.scale_with_robots is true")


def _tiled(cfg: Config) -> Config:
    """The scaled world: k x k copies of the thesis arena (k = round(sqrt(N / 20)), so each
    tile holds about the thesis default's 20 robots), every tile with the thesis's own sink,
    dock, three exchange points and 50 blobs, and a home block along its south edge: each
    station serves about as many robots as in the thesis world, at any N."""
    base = defaults(False)
    tile = float(base["arena"]["side"])
    k = max(1, round(math.sqrt(cfg.robots.count / ROBOTS_PER_TILE)))
    origins = [(tile * i, tile * j) for j in range(k) for i in range(k)]

    def place(points):
        return [(round(ox + x, 6), round(oy + y, 6)) for ox, oy in origins for x, y in points]
    w = base["world"]
    world = cfg.world.model_copy(update=dict(
        sinks=place(w["sinks"]), docks=place(w["docks"]), exchange_points=place(w["exchange_points"]),
        blobs=int(w["blobs"]) * k * k))
    arena = cfg.arena.model_copy(update=dict(side=tile * k, tile=tile, tiles=k))
    return cfg.model_copy(update=dict(arena=arena, world=world))


def resolve(cfg: Config) -> Config:
    """Fill every derived value so the returned config states the whole scenario."""
    if cfg.arena.scale_with_robots:
        cfg = _tiled(cfg)
    else:
        missing = [k for k in ("sinks", "docks", "exchange_points", "blobs")
                   if getattr(cfg.world, k) is None]
        if missing:
            raise ConfigError(f"world.{missing[0]}: needed unless arena.scale_with_robots is true")
        side = _default_side(cfg)
        cfg = cfg.model_copy(update=dict(arena=cfg.arena.model_copy(update=dict(
            side=side, tile=side, tiles=1))))
    task = cfg.task
    if task.far_threshold is None:  # half the (tile's) side, as the thesis's request rule says
        task = task.model_copy(update=dict(far_threshold=cfg.arena.tile / 2.0))
    out = cfg.model_copy(update=dict(task=task))
    _check_world(out)
    out._derived = _derive(out)
    return out


def _check_world(cfg: Config) -> None:
    side = cfg.arena.side
    n = int(side // cfg.arena.cell)
    if n < 1:
        raise ConfigError(f"arena.cell: {cfg.arena.cell} is larger than the arena side {side}")
    for key in ("sinks", "docks", "exchange_points"):
        pts = getattr(cfg.world, key)
        if not pts:
            raise ConfigError(f"world.{key}: at least one point is needed")
        for p in pts:
            if not (0 < p[0] < side and 0 < p[1] < side):
                raise ConfigError(f"world.{key}: point {tuple(p)} is outside the {side} m arena")
    if n * n > MAX_CELLS:
        raise ConfigError(f"arena.side: {side} m in {cfg.arena.cell} m cells is {n * n:,} cells; "
                          f"at most {MAX_CELLS:,} are supported")
    if cfg.run.time_limit / cfg.run.dt >= MAX_TICKS:
        raise ConfigError(f"run.time_limit: {cfg.run.time_limit} s is more than {MAX_TICKS:,} "
                          "ticks (the log's tick counter is 32 bits)")
    if cfg.world.blobs > n * n:
        raise ConfigError(f"world.blobs: {cfg.world.blobs} blobs do not fit in {n * n} cells")
    if not cfg.world.colours:
        raise ConfigError("world.colours: at least one colour is needed")
    for f in cfg.faults:
        if f.robot >= cfg.robots.count:
            raise ConfigError(f"faults.robot: robot {f.robot} does not exist (robots.count = {cfg.robots.count})")
    if cfg.chargers.count >= cfg.robots.count and cfg.chargers.mode == "fixed":
        raise ConfigError(f"chargers.count: {cfg.chargers.count} energy robots leave no robot to "
                          f"gather (robots.count = {cfg.robots.count})")
    if 2 * cfg.robots.radius >= side:
        raise ConfigError("robots.radius: robots do not fit in the arena")
    t = cfg.threshold
    if t is not None and t.thresholds and len(t.thresholds) != cfg.robots.count:
        raise ConfigError(f"threshold.thresholds: {len(t.thresholds)} thresholds for "
                          f"{cfg.robots.count} robots (give one each, or [] to draw them)")


def _derive(cfg: Config) -> Derived:
    """Every derived value of a resolved scenario, once."""
    e = cfg.energy
    # E_min = k * arena diagonal * lambda (k = energy.emin_diagonals, 2 in the thesis); in a
    # tiled world, the diagonal of one tile (every tile has its own dock)
    emin = e.emin_diagonals * math.sqrt(2.0) * cfg.arena.tile * e.lambda_
    multiple = dict(zip(ENERGY_LEVELS, (1.0, 2.0, e.emax), strict=True))
    capacity = emin * multiple[e.level] if isinstance(e.level, str) else float(e.level)
    t = cfg.task.timeout
    named = {"tmin": cfg.task.tmin, "2tmin": 2 * cfg.task.tmin, "tmax": cfg.task.tmax}
    timeout = named[t] if isinstance(t, str) else float(t)
    r = cfg.comm.range
    comm = math.sqrt(2.0) * cfg.arena.side + 1.0 if r == "global" else float(r)
    return Derived(emin=emin, energy_capacity=capacity, timeout_s=timeout, comm_range=comm,
                   strategy_name=STRATEGY_NAMES[int(cfg.task.strategy)])
