"""A pool of worker processes that survives its workers and does not outlive its parent.

`concurrent.futures.ProcessPoolExecutor` breaks as a whole when one worker dies (every run in
flight is lost, nothing more starts) and leaves its workers running when the parent is killed.
Here each worker is a spawned process on a pipe of its own, given one job at a time: a worker
that dies loses only its own job, which the caller may hand to a fresh worker; and a worker
ends when its parent does (on Linux the kernel's parent-death signal; everywhere a watchdog
thread that sees the parent gone), so no orphan writes into a folder afterwards.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait

_PR_SET_PDEATHSIG = 1
WATCHDOG_S = 1.0  # how often a worker looks whether its parent is still there


def _bind_to_parent(parent: int) -> None:
    """This process ends when `parent` does."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent:  # it died before the signal was armed
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(WATCHDOG_S)
            if os.getppid() != parent:
                os._exit(1)
    threading.Thread(target=watch, daemon=True, name="parent-watchdog").start()


def _serve(conn: Connection, parent: int, fn: Callable, setup: Callable | None) -> None:
    _bind_to_parent(parent)
    if setup is not None:
        setup()
    while True:
        try:
            job = conn.recv()
        except EOFError:
            return
        if job is None:
            return
        conn.send(fn(job))


@contextlib.contextmanager
def _sigint_deferred():
    """SIGINT held back (delivered on leaving) in the main thread: bookkeeping stays whole."""
    main = threading.current_thread() is threading.main_thread()
    if main:
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        if main:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


@dataclass
class _Worker:
    proc: multiprocessing.process.BaseProcess
    conn: Connection
    job: object = None  # the job it is running, None when idle


@dataclass
class Died:
    """A job whose worker died before it answered."""

    job: object
    exitcode: int | None

    @property
    def how(self) -> str:
        c = self.exitcode
        if c is not None and c < 0:
            try:
                return f"killed by {signal.Signals(-c).name}"
            except ValueError:
                return f"killed by signal {-c}"
        return f"exited with code {c}"


class WorkerPool:
    """`n` workers running `fn(job)` in spawned processes (`setup()` first in each)."""

    def __init__(self, n: int, fn: Callable, setup: Callable | None = None):
        self.ctx = multiprocessing.get_context("spawn")
        self.fn, self.setup = fn, setup
        self.workers = [self._start() for _ in range(max(1, n))]

    def _start(self) -> _Worker:
        ours, theirs = self.ctx.Pipe()
        proc = self.ctx.Process(target=_serve, args=(theirs, os.getpid(), self.fn, self.setup),
                                daemon=True, name="swarmlog-worker")
        proc.start()
        theirs.close()
        return _Worker(proc, ours)

    def run(self, jobs: list, stop: Callable[[], bool] = lambda: False, poll: float = 0.5,
            timeout: float | None = None) -> Iterator[tuple[object, object]]:
        """Yield (job, result) as jobs finish, or (job, Died) when a worker died running it
        (a fresh worker takes its place). Stops handing out jobs once `stop()` is true, and
        returns when the jobs in flight are answered (or after `timeout` seconds). Ctrl-C
        (KeyboardInterrupt) is taken only while waiting, so which worker runs what is never
        half-updated."""
        queue = list(jobs)
        queue.reverse()
        give_up = None if timeout is None else time.monotonic() + timeout
        while True:
            with _sigint_deferred():
                for k, w in enumerate(self.workers):
                    if w.job is None and queue and not stop():
                        if not w.proc.is_alive():  # died idle: replace it before it gets a job
                            w.proc.join(5)
                            w = self.workers[k] = self._start()
                        w.conn.send(queue[-1])
                        w.job = queue.pop()
                busy = [w for w in self.workers if w.job is not None]
            if not busy or (give_up is not None and time.monotonic() > give_up):
                return
            ready = set(wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], poll))
            with _sigint_deferred():
                done = self._collect(ready)
            yield from done

    def _collect(self, ready: set) -> list[tuple[object, object]]:
        """The answers and deaths among the ready workers; dead ones replaced."""
        done = []
        for k, w in enumerate(self.workers):
            if w.job is None:
                continue
            if w.conn in ready:
                try:
                    result = w.conn.recv()
                except (EOFError, OSError):
                    pass
                else:
                    done.append((w.job, result))
                    w.job = None
                    continue
            if w.conn in ready or w.proc.sentinel in ready:
                w.proc.join(5)
                done.append((w.job, Died(w.job, w.proc.exitcode)))
                self.workers[k] = self._start()
        return done

    def signal_busy(self, sig: int) -> None:
        """Send `sig` to the workers running a job (Ctrl-C for the parent alone)."""
        for w in self.workers:
            if w.job is not None and w.proc.pid is not None:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(w.proc.pid, sig)

    def close(self, timeout: float = 10.0) -> None:
        """Ask every worker to end, then end the ones that do not."""
        for w in self.workers:
            with contextlib.suppress(OSError, BrokenPipeError):
                w.conn.send(None)
        deadline = time.monotonic() + timeout
        for w in self.workers:
            w.proc.join(max(0.0, deadline - time.monotonic()))
            if w.proc.is_alive():
                w.proc.kill()
                w.proc.join(5)
            w.conn.close()
