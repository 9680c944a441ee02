"""Deterministic 2D swarm simulator: the engine (core/) runs a controller (controllers/, the
thesis's dynamic task allocation by default) in a world (world/) through compiled kernels
(kernels/), from a scenario's config (config/)."""

from swarmlog.sim.config import Config, ConfigError, load_config, resolve
from swarmlog.sim.core.engine import Simulation
from swarmlog.sim.core.types import TickOutput

__all__ = ["Config", "ConfigError", "Simulation", "TickOutput", "load_config", "resolve"]
