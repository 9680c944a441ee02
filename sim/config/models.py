"""The scenario's models: every section of a scenario, validated (pydantic)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, field_validator, model_validator

from swarmlog import SwarmlogError
from swarmlog.levels import ENERGY_LEVELS, STRATEGIES, STRATEGY_NAMES, TIMEOUT_LEVELS  # noqa: E402, F401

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
    emax: Annotated[float, Field(gt=2)]  # the level emax, in E_min: the thesis has E_max >> 2 E_min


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
    answer: Literal["one", "every"]  # an available robot applies to one open request at a time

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


class ThresholdCfg(_Section):
    """The response-threshold controller's thresholds (controller = "threshold"): robot i
    volunteers to relay with probability s^2 / (s^2 + theta_i^2), s the open requests it can
    serve. theta_i is `thresholds[i]` when given, else `mean` x (1 +- `spread`), drawn once per
    robot from the run's seed."""

    mean: Pos
    spread: Annotated[float, Field(ge=0, lt=1)]
    thresholds: list[Pos]  # per robot; [] to draw them from mean and spread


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


@dataclass(frozen=True)
class Derived:
    """The values a resolved scenario derives from its keys, computed once (config/resolve.py)."""

    emin: float  # E_min: energy.emin_diagonals x (a tile's) diagonal x lambda
    energy_capacity: float  # a full battery, E, for energy.level
    timeout_s: float  # the recruitment timeout T in seconds, for task.timeout
    comm_range: float  # the radio range in metres ("global": past the arena's diagonal)
    strategy_name: str


class Config(_Section):
    """A whole scenario. Everything the simulation reads is here. No field has a default of its
    own: every scenario is read over data/scenarios/thesis.toml, the one source of the thesis's
    numbers (`from_dict`)."""

    name: str
    controller: Annotated[str, Field(min_length=1)]  # a bundled name or "package.module:Class"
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
    # the response-threshold controller's section: absent (None, and not recorded) for others
    threshold: ThresholdCfg | None = None
    _derived: Derived | None = PrivateAttr(default=None)

    @property
    def derived(self) -> Derived:
        """What the resolved scenario derives (E_min, E, T in seconds, the radio range)."""
        if self._derived is None:
            raise ConfigError("an unresolved config: load it with load_config() or resolve() it")
        return self._derived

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

