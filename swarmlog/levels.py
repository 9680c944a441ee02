"""The thesis's named levels and strategies, shared by the config (sim/) and the tools that
read recordings (metrics/), which never import sim/: their names, their values and their order."""

from __future__ import annotations

ENERGY_LEVELS = ("emin", "2emin", "emax")  # E_min, 2 E_min, energy.emax x E_min
TIMEOUT_LEVELS = ("tmin", "2tmin", "tmax")
STRATEGY_NAMES = {0: "max_energy", 1: "nearest"}
STRATEGIES = {"max_energy": 0, "nearest": 1, "0": 0, "1": 1}
LEVEL_ORDER = {**{k: i for i, k in enumerate(ENERGY_LEVELS)}, **{k: i for i, k in enumerate(TIMEOUT_LEVELS)}}
# the thesis grid's four parameters, by the letters its tables use
GRID_PARAMS = {"T": "task.timeout", "E": "energy.level", "N": "robots.count", "S": "task.strategy"}
