"""Ctrl-C that is never lost: a process-wide flag beside the KeyboardInterrupt.

Some libraries catch every exception, KeyboardInterrupt included, in code a command runs while
it loads (imports, compiled-kernel caches): a Ctrl-C raised there vanishes. The command's
SIGINT handler (`install`, for the `swarmlog` command only: a library must not take a
process's signals) sets `INTERRUPTED` and then raises as Python would, but not inside an import
(there it would come out as an ImportError with a traceback): the command raises it at its next
`check()`, after its imports. The places that start long work (`sim/core/driver.py`
`sigint_sets`, the sweep's dispatcher) look at the flag, so a swallowed Ctrl-C still stops them.
"""

from __future__ import annotations

import signal
import threading

INTERRUPTED = threading.Event()


def _importing(frame) -> bool:
    """Is this frame (or one it was called from) importing a module? A KeyboardInterrupt raised
    there may come out as an ImportError (numba's C extensions turn it into one, and print its
    traceback on the way)."""
    while frame is not None:
        if frame.f_code.co_filename.startswith("<frozen importlib"):
            return True
        frame = frame.f_back
    return False


def _on_sigint(signum, frame) -> None:
    INTERRUPTED.set()
    if _importing(frame):
        return  # taken at the next check() (or by the run loop's stop flag)
    raise KeyboardInterrupt


def check() -> None:
    """Raise KeyboardInterrupt if the command got a Ctrl-C it has not acted on yet."""
    if INTERRUPTED.is_set():
        raise KeyboardInterrupt


def install() -> None:
    """In the main thread, where SIGINT has Python's default handler (a shell that started
    the command in the background has it ignored, and that is left alone)."""
    if threading.current_thread() is threading.main_thread() and \
            signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _on_sigint)
