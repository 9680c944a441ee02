"""Ctrl-C that is never lost: a process-wide flag beside the KeyboardInterrupt.

Some libraries catch every exception, KeyboardInterrupt included, in code a command runs while
it loads (imports, compiled-kernel caches): a Ctrl-C raised there vanishes. The command's
SIGINT handler (`install`, for the `swarmlog` command only: a library must not take a
process's signals) sets `INTERRUPTED` and then raises as Python would; the places that start
long work (`sim/driver.py` `sigint_sets`, the sweep's dispatcher) look at the flag, so a
swallowed Ctrl-C still stops them.
"""

from __future__ import annotations

import signal
import threading

INTERRUPTED = threading.Event()


def _on_sigint(signum, frame) -> None:
    INTERRUPTED.set()
    raise KeyboardInterrupt


def install() -> None:
    """In the main thread, where SIGINT has Python's default handler (a shell that started
    the command in the background has it ignored, and that is left alone)."""
    if threading.current_thread() is threading.main_thread() and \
            signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _on_sigint)
