"""The controllers: the task-allocation rules a swarm runs, one wing each."""
