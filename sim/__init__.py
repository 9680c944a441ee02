"""Deterministic 2D swarm simulator of the thesis's dynamic task allocation."""

from swarmlog.sim.config import Config, ConfigError, load_config, resolve
from swarmlog.sim.core.engine import Simulation, TickOutput, run

__all__ = ["Config", "ConfigError", "Simulation", "TickOutput", "load_config", "resolve", "run"]
