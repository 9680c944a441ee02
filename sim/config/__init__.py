"""Scenario configuration: the models (models.py), the files (files.py), loading with overrides
(load.py) and resolution, which computes every derived value once (resolve.py)."""

from swarmlog.sim.config.files import (
    DATA_DIR,
    THESIS_SCENARIO,
    bundled,
    defaults,
    find_file,
    read_toml,
)
from swarmlog.sim.config.load import (
    apply_overrides,
    config_dict,
    config_hash,
    from_dict,
    load_config,
    parse_value,
)
from swarmlog.sim.config.models import (
    ENERGY_LEVELS,
    MAX_CELLS,
    MAX_TICKS,
    STRATEGIES,
    STRATEGY_NAMES,
    TIMEOUT_LEVELS,
    ArenaCfg,
    ChargersCfg,
    CommCfg,
    Config,
    ConfigError,
    Derived,
    EnergyCfg,
    FaultCfg,
    NavCfg,
    RecoveryCfg,
    RobotsCfg,
    RunCfg,
    SensorsCfg,
    TaskCfg,
    TerminateCfg,
    ThresholdCfg,
    WorldCfg,
)
from swarmlog.sim.config.resolve import resolve

__all__ = [
    "DATA_DIR", "ENERGY_LEVELS", "MAX_CELLS", "MAX_TICKS", "STRATEGIES", "STRATEGY_NAMES",
    "THESIS_SCENARIO", "TIMEOUT_LEVELS", "ArenaCfg", "ChargersCfg", "CommCfg", "Config",
    "ConfigError", "EnergyCfg", "FaultCfg", "NavCfg", "RecoveryCfg", "RobotsCfg", "RunCfg",
    "SensorsCfg", "TaskCfg", "TerminateCfg", "ThresholdCfg", "WorldCfg", "apply_overrides", "bundled",
    "Derived", "config_dict", "config_hash", "defaults",
    "find_file", "from_dict", "load_config", "parse_value", "read_toml", "resolve",
]
