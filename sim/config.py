"""Scenario configuration: TOML in, validated and resolved parameters out."""

from __future__ import annotations

import functools
import hashlib
import json
import math
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

import swarmlog.data
from swarmlog import SwarmlogError

DATA_DIR = Path(swarmlog.data.__file__).resolve().parent  # data/, installed as swarmlog.data
THESIS_SCENARIO = DATA_DIR / "scenarios" / "thesis.toml"


def bundled(kind: str) -> dict[str, Path]:
    """The shipped files of a kind ("scenarios" or "experiments"), by name."""
    return {p.stem: p for p in sorted((DATA_DIR / kind).glob("*.toml"))}


def find_file(name: str | Path, kind: str) -> Path:
    """A scenario or experiment given as a path, or by the name of a bundled one."""
    p = Path(name)
    if p.is_file():
        return p
    ship = bundled(kind)
    if str(name) in ship:
        return ship[str(name)]
    what = kind[:-1]
    raise ConfigError(f"{name}: no such {what} file, nor a bundled {what} "
                      f"(bundled: {', '.join(ship) or 'none'}; see `swarmlog scenarios`)")

ENERGY_LEVELS = {"emin": 1.0, "2emin": 2.0, "emax": 4.0}
TIMEOUT_LEVELS = ("tmin", "2tmin", "tmax")
STRATEGIES = {"max_energy": 0, "nearest": 1, "0": 0, "1": 1}
STRATEGY_NAMES = {0: "max_energy", 1: "nearest"}

MAX_CELLS = 1 << 24  # about 4,100 m x 4,100 m at 1 m cells (the 100,000-robot scaled world: 1,060 m)
MAX_TICKS = 1 << 32
Point = tuple[float, float]
Pos = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]


class ConfigError(SwarmlogError):
    """A scenario that cannot be run: unknown key, wrong type or impossible value."""


def _named_or_number(v: str | float, names, number: str, ok) -> str | float:
    """A named level (emin, tmax, ...) or a number that passes `ok`."""
    if isinstance(v, str) and v in names or not isinstance(v, str) and ok(v):
        return v
    raise ValueError(f"must be one of {', '.join(names)} or {number}")


class _Section(BaseModel):
    # strict (validated from JSON, so TOML arrays still make tuples): "0" is not a bool nor "14"
    # an int, and every number is finite
    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True, strict=True,
                              allow_inf_nan=False)


class RunCfg(_Section):
    seed: Annotated[int, Field(ge=0)]
    time_limit: Pos
    dt: Pos
    physics_substeps: Annotated[int, Field(ge=1, le=100)]


class ArenaCfg(_Section):
    side: Pos | None = None  # derived when scale_with_robots: tiles x tile
    cell: Pos
    scale_with_robots: bool
    tile: Pos | None = None  # the thesis arena a scaled world is tiled with (derived: 15 m)
    tiles: Annotated[int, Field(ge=1)] | None = None  # tiles per side (derived: round(sqrt(N/20)))


class WorldCfg(_Section):
    sinks: list[Point] | None = None
    docks: list[Point] | None = None
    exchange_points: list[Point] | None = None
    area_radius: Pos
    blobs: Annotated[int, Field(ge=0)] | None = None
    colours: tuple[str, ...]


class RobotsCfg(_Section):
    count: Annotated[int, Field(ge=1, le=100_000)]
    radius: Pos
    wheel_base: Pos
    max_speed: Pos
    buffer_capacity: Annotated[int, Field(ge=1)]
    slot_spacing: Pos
    slots_per_row: Annotated[int, Field(ge=1)] | None  # None: as many as fit
    slot_keepout: NonNeg
    slot_first_row_y: Pos


class SensorsCfg(_Section):
    proximity_count: Annotated[int, Field(ge=1, le=360)]
    proximity_range: Pos


class NavCfg(_Section):
    mode: Literal["alg2", "field"]
    field_range: Pos
    field_repulsion: Pos
    field_tangent: NonNeg
    reach: Pos
    turn_threshold: Pos
    k_heading: Pos
    turn_speed: Annotated[float, Field(gt=0, le=1)]
    stuck_window: Pos
    stuck_progress: Pos
    escape_time: Pos
    stuck_give_up: Annotated[int, Field(ge=1)]
    front_half_angle: Annotated[float, Field(gt=0, le=3.1416)]  # rad: obstacles here block


class EnergyCfg(_Section):
    level: str | float
    lambda_: Annotated[float, Field(gt=0, alias="lambda")]
    emin_diagonals: Pos
    margin: NonNeg
    reserve: NonNeg
    charge_time: NonNeg
    per_radian: NonNeg
    sensing: NonNeg

    @field_validator("level")
    @classmethod
    def _level(cls, v: str | float) -> str | float:
        return _named_or_number(v, ENERGY_LEVELS, "a positive number", lambda x: x > 0)


class CommCfg(_Section):
    range: Pos | Literal["global"]  # "global": every robot hears every other one, in one hop
    hop_limit: Annotated[int, Field(ge=1, le=1000)]
    loss: Annotated[float, Field(ge=0, lt=1)]
    persist: bool
    persist_period: Pos


class TaskCfg(_Section):
    strategy: int | str
    timeout: str | float
    tmin: NonNeg
    tmax: NonNeg
    sense_time: NonNeg
    transfer_time: NonNeg
    transfer_range: Pos
    rendezvous_timeout: Pos
    far_threshold: Pos | None = None  # None: half the arena side
    confirm_timeout: Pos
    standby: NonNeg
    idle_recheck: Pos
    multi_collect: bool  # future work: a relayer may collect from several gatherers (room allowing)
    exchange: Literal["fixed", "dynamic"]  # future work: dynamic = the gatherer picks the point
    exchange_fraction: Annotated[float, Field(gt=0, lt=1)]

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
        return _named_or_number(v, TIMEOUT_LEVELS, "seconds >= 0", lambda x: x >= 0)


class RecoveryCfg(_Section):
    """Future work: data-loss handling. A robot's holdings in the shared table lapse `lease`
    s after it stops refreshing them (it died); their cells are then visited again."""

    enabled: bool
    lease: Pos


class ChargersCfg(_Section):
    """Future work, Task C: energy robots (sim/energy.py)."""

    count: Annotated[int, Field(ge=0)]  # sections, one energy robot each; 0: none
    mode: Literal["fixed", "dynamic"]
    store: Pos  # the store, in full batteries (E)
    rate: Pos  # energy units per second transferred
    range: Pos  # m from the robot it charges
    wait: Pos  # s a robot low on energy waits for an offer before driving to the dock
    serve_timeout: Pos  # s an accepted energy robot has to arrive
    refill_below: Annotated[float, Field(ge=0, lt=1)]  # share of the store: refill at the dock


class TerminateCfg(_Section):
    reach: Pos
    fallback_radius: Pos
    fallback_after: Pos
    give_up_after: Pos  # s without progress anywhere: park where it stands


class FaultCfg(_Section):
    robot: Annotated[int, Field(ge=0)]
    kind: Literal["mute", "drain"]
    start: NonNeg = 0.0
    factor: Pos = 1.0


class Config(_Section):
    """A whole scenario. Everything the simulation reads is here. No field has a default of its
    own: every scenario is read over data/scenarios/thesis.toml, the one source of the thesis's
    numbers (`from_dict`)."""

    name: str
    run: RunCfg
    arena: ArenaCfg
    world: WorldCfg
    robots: RobotsCfg
    sensors: SensorsCfg
    nav: NavCfg
    energy: EnergyCfg
    comm: CommCfg
    task: TaskCfg
    terminate: TerminateCfg
    recovery: RecoveryCfg
    chargers: ChargersCfg
    faults: list[FaultCfg]

    @model_validator(mode="after")
    def _consistent(self) -> Config:
        if self.arena.scale_with_robots:
            given = [k for k in ("sinks", "docks", "exchange_points", "blobs")
                     if getattr(self.world, k) is not None]
            given[:0] = [f"arena.{k}" for k in ("side", "tile", "tiles")
                         if getattr(self.arena, k) is not None]
            if given:
                raise ValueError(f"arena.scale_with_robots derives {', '.join(given)}: do not set them")
        return self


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


def emin(cfg: Config) -> float:
    """E_min = k * arena diagonal * lambda (k = energy.emin_diagonals, 2 in the thesis); in a
    tiled world, the diagonal of one tile (every tile has its own dock)."""
    return cfg.energy.emin_diagonals * math.sqrt(2.0) * cfg.arena.tile * cfg.energy.lambda_


def energy_capacity(cfg: Config) -> float:
    """Full battery E for the config's energy level."""
    lvl = cfg.energy.level
    return emin(cfg) * ENERGY_LEVELS[lvl] if isinstance(lvl, str) else float(lvl)


def comm_range(cfg: Config) -> float:
    """The radio range in metres ("global": beyond the arena's diagonal)."""
    r = cfg.comm.range
    return math.sqrt(2.0) * cfg.arena.side + 1.0 if r == "global" else float(r)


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
    msg = first["msg"].removeprefix("Value error, ")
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


def _check_key(key: str) -> None:
    """A --set key must name a scenario key: say which part does not, and what is there."""
    model: type[BaseModel] | None = Config
    for depth, part in enumerate(key.split(".")):
        if model is None:
            raise ConfigError(f"--set {key}: {'.'.join(key.split('.')[:depth])} is a value, not a section")
        fields = {f.alias or name: f for name, f in model.model_fields.items()}
        if part not in fields:
            where = ".".join(key.split(".")[:depth]) or "a scenario"
            raise ConfigError(f"--set {key}: unknown key {part!r}; {where} has "
                              f"{', '.join(sorted(fields))}")
        ann = fields[part].annotation
        model = ann if isinstance(ann, type) and issubclass(ann, BaseModel) else None


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    data = json.loads(json.dumps(data))  # deep copy of plain data
    for item in overrides:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--set {item!r}: expected key=value, e.g. robots.count=14")
        _check_key(key)
        node = data
        parts = key.split(".")
        for p in parts[:-1]:
            nxt = node.setdefault(p, {})
            if not isinstance(nxt, dict):
                raise ConfigError(f"{key}: {p} is not a section")
            node = nxt
        node[parts[-1]] = parse_value(value.strip())
    return data


# what a scaled world derives from N: not inherited from the thesis defaults when scaling
SCALED_DERIVES = (("arena", "side"), ("world", "sinks"), ("world", "docks"),
                  ("world", "exchange_points"), ("world", "blobs"))


@functools.cache
def _thesis_text() -> str:
    return THESIS_SCENARIO.read_text(encoding="utf-8")


def defaults(scaled: bool = False) -> dict:
    """The thesis scenario's values (data/scenarios/thesis.toml), the base every scenario is
    read over; without what a scaled world derives when `scaled`."""
    base = tomllib.loads(_thesis_text())
    if scaled:
        for section, key in SCALED_DERIVES:
            base[section].pop(key, None)
    return base


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(base[k], v) if isinstance(v, dict) and isinstance(base.get(k), dict) else v
    return out


def from_dict(data: dict, overrides: list[str] | None = None, seed: int | None = None) -> Config:
    """A scenario (plain data, as read from TOML) over the thesis defaults, with `--set`
    overrides and the seed, validated and resolved."""
    data = apply_overrides(data, overrides or [])
    if seed is not None:
        data.setdefault("run", {})["seed"] = seed
    arena = data.get("arena")
    scaled = isinstance(arena, dict) and arena.get("scale_with_robots") is True
    data = _merge(defaults(scaled), data)
    try:
        text = json.dumps(data, allow_nan=True)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"config: a value TOML allows but a scenario cannot hold ({e})") from None
    try:
        cfg = Config.model_validate_json(text)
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
    if path is not None:
        path = find_file(path, "scenarios")
    data = read_toml(path if path is not None else THESIS_SCENARIO)
    data.setdefault("name", Path(path).stem if path is not None else "thesis")
    return from_dict(data, overrides, seed)


def config_dict(cfg: Config) -> dict:
    return cfg.model_dump(mode="json", by_alias=True)


def config_hash(cfg: Config) -> str:
    """Stable hash of the resolved config (seed included)."""
    blob = json.dumps(config_dict(cfg), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:16]
