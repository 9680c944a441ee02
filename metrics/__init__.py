"""swarmlog.metrics."""
