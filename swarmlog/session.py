"""One recorded run: the simulation driven to its end (sim/driver.py) with the MCAP writer
observing it, and optionally a progress report, real-time pacing and more observers (a live
view). The recorder only writes; this module puts a run together."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from swarmlog import SwarmlogError
from swarmlog.recorder.writer import RecordingWriter
from swarmlog.sim.config import Config
from swarmlog.sim.driver import Observer, Pacer, Progress, drive
from swarmlog.sim.engine import Counters, Simulation


@dataclass
class RecordResult:
    path: Path
    outcome: str
    ticks: int
    sim_seconds: float
    wall_seconds: float
    size: int
    counters: Counters | None = None  # what the simulator counted in memory, for cross-checks

    @property
    def realtime_factor(self) -> float:
        return self.sim_seconds / self.wall_seconds if self.wall_seconds > 0 else math.inf


def record(cfg: Config, path: str | Path, force: bool = False,
           progress: Callable[[int, int], None] | None = None, realtime: float | None = None,
           observers: Sequence[Observer] = (),
           attach: Sequence[Callable[[RecordingWriter], Observer]] = ()) -> RecordResult:
    """Run `cfg` and write it to `path`. Ctrl-C ends the file cleanly as `interrupted`.

    `observers` see every tick's output after it is written; each factory in `attach` builds
    one from the writer (a live view reads the world message and each tick's encoded messages
    from it). `progress(tick, max_ticks)` is called every 50 ticks; `realtime` paces the run
    to that many times real time. None of them changes the recording."""
    path = Path(path)
    if path.exists() and not force:
        raise SwarmlogError(f"{path} exists: pass --force to overwrite it")
    if not path.parent.exists():
        raise SwarmlogError(f"{path.parent}: no such directory")
    t0 = time.perf_counter()
    sim = Simulation(cfg)
    with RecordingWriter(path, cfg, sim.world) as writer:
        chain: list[Observer] = [writer, *observers, *(make(writer) for make in attach)]
        if progress is not None:
            chain.append(Progress(progress, sim.max_ticks))
        if realtime:
            chain.append(Pacer(cfg.run.dt, realtime))
        run = drive(sim, chain)
    wall = time.perf_counter() - t0
    return RecordResult(path, run.outcome, run.ticks, run.ticks * cfg.run.dt, wall,
                        path.stat().st_size, sim.counters)
