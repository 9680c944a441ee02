"""swarmlog: record, replay and measure robot-swarm experiments."""

__version__ = "0.1.0"


class SwarmlogError(Exception):
    """Base of every error swarmlog reports to a user as one clear line."""
