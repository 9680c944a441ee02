"""Replay recordings into Rerun, from the recording alone."""

from swarmlog.replay.run import replay

__all__ = ["replay"]
