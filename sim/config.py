"""Scenario configuration: TOML in, validated and resolved parameters out."""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from swarmlog import SwarmlogError

DATA_DIR = Path(__file__).resolve().parent.parent / "data"
THESIS_SCENARIO = DATA_DIR / "scenarios" / "thesis.toml"

ENERGY_LEVELS = {"emin": 1.0, "2emin": 2.0, "emax": 4.0}
TIMEOUT_LEVELS = ("tmin", "2tmin", "tmax")
STRATEGIES = {"max_energy": 0, "nearest": 1, "0": 0, "1": 1}
STRATEGY_NAMES = {0: "max_energy", 1: "nearest"}

Point = tuple[float, float]
Pos = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]


class ConfigError(SwarmlogError):
    """A scenario that cannot be run: unknown key, wrong type or impossible value."""


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)


class RunCfg(_Section):
    seed: Annotated[int, Field(ge=0)] = 0
    time_limit: Pos = 3600.0
    dt: Pos = 0.1
    physics_substeps: Annotated[int, Field(ge=1, le=100)] = 1


class ArenaCfg(_Section):
    side: Pos | None = None  # None: 15 m, or 15*sqrt(N/20) when scale_with_robots
    cell: Pos = 1.0
    scale_with_robots: bool = False


class WorldCfg(_Section):
    sinks: list[Point] | None = None
    docks: list[Point] | None = None
    exchange_points: list[Point] | None = None
    area_radius: Pos = 0.5
    blobs: Annotated[int, Field(ge=0)] | None = None
    colours: tuple[str, ...] = ("red", "green", "blue")


class RobotsCfg(_Section):
    count: Annotated[int, Field(ge=1, le=100_000)] = 20
    radius: Pos = 0.085
    wheel_base: Pos = 0.14
    max_speed: Pos = 0.30
    buffer_capacity: Annotated[int, Field(ge=1)] = 1
    slot_spacing: Pos = 0.5
    slots_per_row: Annotated[int, Field(ge=1)] | None = 10  # None: as many as fit
    slot_keepout: NonNeg = 0.8
    slot_first_row_y: Pos = 0.5


class SensorsCfg(_Section):
    proximity_count: Annotated[int, Field(ge=1, le=360)] = 24
    proximity_range: Pos = 0.10


class NavCfg(_Section):
    reach: Pos = 0.2
    turn_threshold: Pos = 0.6
    k_heading: Pos = 2.0
    turn_speed: Annotated[float, Field(gt=0, le=1)] = 0.5
    stuck_window: Pos = 5.0
    stuck_progress: Pos = 0.05
    escape_time: Pos = 1.5
    stuck_give_up: Annotated[int, Field(ge=1)] = 3
    front_half_angle: Annotated[float, Field(gt=0, le=3.1416)] = 1.0472  # rad: obstacles here block


class EnergyCfg(_Section):
    level: str | float = "2emin"
    lambda_: Annotated[float, Field(gt=0, alias="lambda")] = 1.0
    emin_diagonals: Pos = 2.0
    margin: NonNeg = 0.2
    reserve: NonNeg = 1.0
    charge_time: NonNeg = 0.0

    @field_validator("level")
    @classmethod
    def _level(cls, v: str | float) -> str | float:
        if isinstance(v, str):
            if v not in ENERGY_LEVELS:
                raise ValueError(f"must be one of {', '.join(ENERGY_LEVELS)} or a positive number")
        elif not v > 0:
            raise ValueError("energy must be > 0")
        return v


class CommCfg(_Section):
    range: Pos = 3.0
    hop_limit: Annotated[int, Field(ge=1, le=1000)] = 8
    loss: Annotated[float, Field(ge=0, lt=1)] = 0.0


class TaskCfg(_Section):
    strategy: int | str = 1
    timeout: str | float = "2tmin"
    tmin: NonNeg = 5.0
    tmax: NonNeg = 30.0
    sense_time: NonNeg = 2.0
    transfer_time: NonNeg = 1.0
    transfer_range: Pos = 0.5
    rendezvous_timeout: Pos = 120.0
    far_threshold: Pos | None = None  # None: half the arena side
    request_slack: NonNeg = 2.0

    @field_validator("strategy")
    @classmethod
    def _strategy(cls, v: int | str) -> int:
        key = str(v)
        if key not in STRATEGIES:
            raise ValueError("must be 0 / max_energy or 1 / nearest")
        return STRATEGIES[key]

    @field_validator("timeout")
    @classmethod
    def _timeout(cls, v: str | float) -> str | float:
        if isinstance(v, str):
            if v not in TIMEOUT_LEVELS:
                raise ValueError(f"must be one of {', '.join(TIMEOUT_LEVELS)} or seconds >= 0")
        elif v < 0:
            raise ValueError("timeout must be >= 0 seconds")
        return v


class TerminateCfg(_Section):
    reach: Pos = 0.2
    fallback_radius: Pos = 1.5
    fallback_after: Pos = 5.0
    give_up_after: Pos = 60.0  # s without progress anywhere: park where it stands


class FaultCfg(_Section):
    robot: Annotated[int, Field(ge=0)]
    kind: Literal["mute", "drain"]
    start: NonNeg = 0.0
    factor: Pos = 1.0


class Config(_Section):
    """A whole scenario. Everything the simulation reads is here."""

    name: str = "thesis"
    run: RunCfg = RunCfg()
    arena: ArenaCfg = ArenaCfg()
    world: WorldCfg = WorldCfg()
    robots: RobotsCfg = RobotsCfg()
    sensors: SensorsCfg = SensorsCfg()
    nav: NavCfg = NavCfg()
    energy: EnergyCfg = EnergyCfg()
    comm: CommCfg = CommCfg()
    task: TaskCfg = TaskCfg()
    terminate: TerminateCfg = TerminateCfg()
    faults: list[FaultCfg] = []

    @model_validator(mode="after")
    def _consistent(self) -> Config:
        if self.arena.scale_with_robots:
            given = [k for k in ("sinks", "docks", "exchange_points", "blobs")
                     if getattr(self.world, k) is not None]
            if self.arena.side is not None:
                given.insert(0, "arena.side")
            if given:
                raise ValueError(f"arena.scale_with_robots derives {', '.join(given)}: do not set them")
        return self


def _default_side(cfg: Config) -> float:
    if cfg.arena.side is not None:
        return cfg.arena.side
    if cfg.arena.scale_with_robots:
        return round(15.0 * math.sqrt(cfg.robots.count / 20.0), 3)
    return 15.0


def resolve(cfg: Config) -> Config:
    """Fill every derived value so the returned config states the whole scenario."""
    side = _default_side(cfg)
    w = cfg.world
    if cfg.arena.scale_with_robots:
        n_cells_side = max(1, int(side // cfg.arena.cell))
        pairs = max(1, int(side // 15.0))
        sinks = [(round(6.5 * side / 15.0 if pairs == 1 else 6.5 + 15.0 * k, 6), 0.5)
                 for k in range(pairs)]
        docks = [(round(8.5 * side / 15.0 if pairs == 1 else 8.5 + 15.0 * k, 6), 0.5)
                 for k in range(pairs)]
        n_xp = max(1, int(round(side / 5.0)))
        step = side / n_xp
        xps = [(round(step * (k + 0.5), 6), round(side / 2, 6)) for k in range(n_xp)]
        blobs = min(round(50 * cfg.robots.count / 20), n_cells_side * n_cells_side)
        world = w.model_copy(update=dict(sinks=sinks, docks=docks, exchange_points=xps, blobs=blobs))
        robots = cfg.robots.model_copy(update=dict(slots_per_row=None))
    else:
        world = w.model_copy(update=dict(
            sinks=w.sinks if w.sinks is not None else [(6.5, 0.5)],
            docks=w.docks if w.docks is not None else [(8.5, 0.5)],
            exchange_points=w.exchange_points if w.exchange_points is not None
            else [(2.5, 7.5), (7.5, 7.5), (12.5, 7.5)],
            blobs=w.blobs if w.blobs is not None else 50))
        robots = cfg.robots
    task = cfg.task
    if task.far_threshold is None:
        task = task.model_copy(update=dict(far_threshold=side / 2.0))
    out = cfg.model_copy(update=dict(arena=cfg.arena.model_copy(update=dict(side=side)),
                                     world=world, robots=robots, task=task))
    _check_world(out)
    return out


def _check_world(cfg: Config) -> None:
    side = cfg.arena.side
    assert side is not None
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
    if cfg.world.blobs > n * n:
        raise ConfigError(f"world.blobs: {cfg.world.blobs} blobs do not fit in {n * n} cells")
    if not cfg.world.colours:
        raise ConfigError("world.colours: at least one colour is needed")
    for f in cfg.faults:
        if f.robot >= cfg.robots.count:
            raise ConfigError(f"faults.robot: robot {f.robot} does not exist (robots.count = {cfg.robots.count})")
    if 2 * cfg.robots.radius >= side:
        raise ConfigError("robots.radius: robots do not fit in the arena")


def emin(cfg: Config) -> float:
    """E_min = k * arena diagonal * lambda (k = energy.emin_diagonals, 2 in the thesis)."""
    return cfg.energy.emin_diagonals * math.sqrt(2.0) * cfg.arena.side * cfg.energy.lambda_


def energy_capacity(cfg: Config) -> float:
    """Full battery E for the config's energy level."""
    lvl = cfg.energy.level
    return emin(cfg) * ENERGY_LEVELS[lvl] if isinstance(lvl, str) else float(lvl)


def timeout_seconds(cfg: Config) -> float:
    t = cfg.task.timeout
    if isinstance(t, str):
        return {"tmin": cfg.task.tmin, "2tmin": 2 * cfg.task.tmin, "tmax": cfg.task.tmax}[t]
    return float(t)


_UNION_TAGS = {"str", "float", "int", "bool", "function-after[_level()]", "tuple[float, float]"}


def _describe(err: ValidationError) -> str:
    first = err.errors()[0]
    # pydantic appends the union member tried ("str", "float") to the location: drop it
    loc = ".".join(str(p) for p in first["loc"] if p not in _UNION_TAGS)
    msg = first["msg"]
    if first["type"] == "extra_forbidden":
        msg = "unknown key"
    elif "input" in first and not isinstance(first["input"], dict | list):
        msg = f"{msg} (got {first['input']!r})"
    more = len(err.errors()) - 1
    return f"{loc or 'config'}: {msg}" + (f" (and {more} more problem{'s' * (more > 1)})" if more else "")


def parse_value(text: str) -> Any:
    """A --set value as TOML would read it; bare words stay strings."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    data = json.loads(json.dumps(data))  # deep copy of plain data
    for item in overrides:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--set {item!r}: expected key=value, e.g. robots.count=14")
        node = data
        parts = key.split(".")
        for p in parts[:-1]:
            nxt = node.setdefault(p, {})
            if not isinstance(nxt, dict):
                raise ConfigError(f"{key}: {p} is not a section")
            node = nxt
        node[parts[-1]] = parse_value(value.strip())
    return data


def from_dict(data: dict, overrides: list[str] | None = None, seed: int | None = None) -> Config:
    data = apply_overrides(data, overrides or [])
    if seed is not None:
        data.setdefault("run", {})["seed"] = seed
    try:
        cfg = Config.model_validate(data)
    except ValidationError as e:
        raise ConfigError(_describe(e)) from None
    return resolve(cfg)


def read_toml(path: str | Path) -> dict:
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{p}: no such scenario file")
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ConfigError(f"{p}: not valid TOML ({e})") from None


def load_config(path: str | Path | None = None, overrides: list[str] | None = None,
                seed: int | None = None) -> Config:
    """Read a scenario TOML (the thesis default when path is None) and resolve it."""
    data = read_toml(path if path is not None else THESIS_SCENARIO)
    data.setdefault("name", Path(path).stem if path is not None else "thesis")
    return from_dict(data, overrides, seed)


def config_dict(cfg: Config) -> dict:
    return cfg.model_dump(mode="json", by_alias=True)


def config_hash(cfg: Config) -> str:
    """Stable hash of the resolved config (seed included)."""
    blob = json.dumps(config_dict(cfg), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:16]
