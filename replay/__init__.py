"""swarmlog.replay."""
