"""The run loop: a simulation driven tick by tick to its end, with observers.

`drive(sim, observers)` is the one place a run is stepped: every tick's output goes to each
observer in order (the MCAP writer, a live view, a progress bar, a pacer), Ctrl-C stops the run
between two ticks (never inside an observer), and at the end each observer that has `close` is
told the outcome. Observers never change the simulation.

While it steps a run, `drive` pauses Python's cyclic garbage collector (and restores it after).
The engine frees everything it makes by reference counting: a tick leaves no cycles behind
(tests/test_sim.py checks it; a simulation's pymunk space, once dropped, is one, collected
after the run), so the collector's passes found nothing, and at N = 10,000 its
passes over the swarm's live objects were a tenth of the run. Every GC_CHECK ticks the count
of objects made since the last pass is looked at: above GC_BACKLOG (an observer that does
make cycles), the youngest generation is collected, so no run grows its memory that way.
"""

from __future__ import annotations

import gc
import signal
import threading
import time
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Protocol

from swarmlog.interrupts import INTERRUPTED
from swarmlog.sim.core.engine import Simulation
from swarmlog.sim.core.types import TickOutput


class Observer(Protocol):
    def __call__(self, out: TickOutput) -> None: ...


@dataclass
class Driven:
    outcome: str  # the simulation's outcome, or "interrupted"
    ticks: int  # ticks stepped
    wall_seconds: float
    first_tick_seconds: float = 0.0  # the first tick, observers included (kernels load there)

    @property
    def last_tick(self) -> int:
        return max(self.ticks - 1, 0)


class Pacer:
    """Sleeps so that simulated time runs at `factor` x wall time (1 = real time)."""

    def __init__(self, dt: float, factor: float):
        self.dt, self.factor = dt, factor
        self.t0: float | None = None
        self.first = 0

    def __call__(self, out: TickOutput) -> None:
        if self.t0 is None:
            self.t0, self.first = time.perf_counter(), out.tick
        ahead = (out.tick - self.first + 1) * self.dt / self.factor - (time.perf_counter() - self.t0)
        if ahead > 0:
            time.sleep(ahead)


class Progress:
    """Calls `report(tick, max_ticks)` every `every` ticks (a progress bar's update)."""

    def __init__(self, report: Callable[[int, int], None], max_ticks: int, every: int = 50):
        self.report, self.max_ticks, self.every = report, max_ticks, every

    def __call__(self, out: TickOutput) -> None:
        if out.tick % self.every == 0:
            self.report(out.tick, self.max_ticks)


@contextmanager
def sigint_sets(stop: threading.Event):
    """While inside, Ctrl-C (SIGINT) sets `stop` instead of raising KeyboardInterrupt (in the
    main thread; elsewhere signals cannot be caught and nothing changes). A Ctrl-C the command
    got before (swarmlog/interrupts.py), that a library swallowed, sets it at once."""
    previous = None
    if INTERRUPTED.is_set():
        stop.set()
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGINT, lambda *_: stop.set())
    try:
        yield stop
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


GC_CHECK = 256  # ticks between looks at the collector's count while it is paused
GC_BACKLOG = 200_000  # objects made (net) since the last pass above which one runs anyway


@contextmanager
def collector_paused():
    """Python's cyclic collector off inside, back as it was after (see the module's doc)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def drive(sim: Simulation, observers: Sequence[Observer] = (),
          stop: threading.Event | None = None) -> Driven:
    """Step `sim` to its end (or until `stop` is set; without one, until Ctrl-C), handing every
    tick to the observers in order. A stop set before the first tick steps none. Observers with
    `close(outcome, last_tick)` are closed at the end, unless one raised."""
    t0 = time.perf_counter()
    if stop is None:
        with sigint_sets(threading.Event()) as own:
            return drive(sim, observers, own)
    ticks = 0
    first = None
    with collector_paused():
        while not sim.done and not stop.is_set():
            out = sim.step()
            for ob in observers:
                ob(out)
            ticks += 1
            if first is None:
                first = time.perf_counter() - t0
            if ticks % GC_CHECK == 0 and gc.get_count()[0] > GC_BACKLOG:
                gc.collect(0)
    done = Driven(sim.outcome if sim.done else "interrupted", ticks, 0.0, first or 0.0)
    for ob in observers:
        close = getattr(ob, "close", None)
        if close is not None:
            close(done.outcome, done.last_tick)
    done.wall_seconds = time.perf_counter() - t0
    return done
