"""One recorded run: the simulation driven to its end (sim/driver.py) with the MCAP writer
observing it, and optionally a progress report, real-time pacing and more observers (a live
view). The recorder only writes; this module puts a run together."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from swarmlog import SwarmlogError, cannot_write
from swarmlog.recorder.writer import HOLD_TICKS, RecordingWriter
from swarmlog.sim.config import Config
from swarmlog.sim.core.driver import Observer, Pacer, Progress, drive, sigint_sets
from swarmlog.sim.core.engine import Counters, Simulation


@dataclass
class RecordResult:
    path: Path
    outcome: str
    ticks: int
    sim_seconds: float
    wall_seconds: float
    size: int
    counters: Counters | None = None  # what the simulator counted in memory, for cross-checks
    compiled_s: float | None = None  # seconds the start spent compiling kernels (first run only)

    @property
    def realtime_factor(self) -> float:
        return self.sim_seconds / self.wall_seconds if self.wall_seconds > 0 else math.inf


def record(cfg: Config, path: str | Path, force: bool = False,
           progress: Callable[[int, int], None] | None = None, realtime: float | None = None,
           observers: Sequence[Observer] = (),
           attach: Sequence[Callable[[RecordingWriter], Observer]] = ()) -> RecordResult:
    """Run `cfg` and write it to `path`. Ctrl-C, at any moment of the call, ends the file
    cleanly as `interrupted` (before the first tick: a file with its config, world and no tick).

    `observers` see every tick's output after it is written; each factory in `attach` builds
    one from the writer (a live view reads the world message and each tick's encoded messages
    from it). `progress(tick, max_ticks)` is called every 50 ticks; `realtime` paces the run
    to that many times real time. None of them changes the recording."""
    path = Path(path)
    if path.is_dir():
        raise SwarmlogError(f"{path}: is a directory")
    if path.exists() and not force:
        raise SwarmlogError(f"{path} exists: pass --force to overwrite it")
    if not path.parent.is_dir():
        raise SwarmlogError(f"{path.parent}: no such directory")
    why = cannot_write(path.parent)
    if why:
        raise SwarmlogError(f"{path}: cannot record there ({why})")
    t0 = time.perf_counter()
    with sigint_sets(threading.Event()) as stop:
        sim = Simulation(cfg)
        # nothing but the writer sees the ticks as they come: it may hold them (HOLD_TICKS)
        hold = 1 if observers or attach or realtime else HOLD_TICKS
        with RecordingWriter(path, cfg, sim.world, sim.controller, hold=hold) as writer:
            chain: list[Observer] = [writer, *observers, *(make(writer) for make in attach)]
            if progress is not None:
                chain.append(Progress(progress, sim.max_ticks))
            if realtime:
                chain.append(Pacer(cfg.run.dt, realtime))
            started = time.perf_counter() - t0
            run = drive(sim, chain, stop)
    wall = time.perf_counter() - t0
    # the kernels load from numba's cache in well under a second: a slower start compiled them
    start = started + run.first_tick_seconds
    compiled = start if start > COMPILING_S else None
    return RecordResult(path, run.outcome, run.ticks, run.ticks * cfg.run.dt, wall,
                        path.stat().st_size, sim.counters, compiled)


COMPILING_S = 3.0  # a start (world, writer, first tick) slower than this compiled the kernels
