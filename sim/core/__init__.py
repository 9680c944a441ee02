"""The engine core: the tick (engine), the run loop (driver), the progress monitor, the
per-robot arrays, and the vocabulary of a tick's output (types)."""
