"""swarmlog.recorder."""
