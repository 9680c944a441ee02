"""swarmlog: record, replay and measure robot-swarm experiments."""

from __future__ import annotations

import errno
import sys

__version__ = "0.1.0"

# exit codes, the same for every command (README, "Exit codes")
EXIT_OK, EXIT_ERROR, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


class SwarmlogError(Exception):
    """Base of every error swarmlog reports to a user as one clear line."""


_CAUSES = {
    errno.ENOSPC: "disk full (no space left on device)",
    errno.EDQUOT: "disk quota exceeded",
    errno.EROFS: "read-only file system",
    errno.EACCES: "permission denied",
    errno.EPERM: "permission denied",
    errno.EISDIR: "is a directory",
    errno.ENOTDIR: "a part of the path is not a directory",
    errno.ENOENT: "no such file or directory",
    errno.EEXIST: "exists already",
    errno.ENAMETOOLONG: "file name too long",
}


# the errors no retry of the same write can get past until someone frees or remounts the disk
DISK_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EROFS)


def os_cause(e: OSError) -> str:
    """The cause of an operating-system error in words (`disk full (no space left on device)`)."""
    return _CAUSES.get(e.errno, e.strerror or str(e))


def describe_os_error(e: OSError, path: object = None) -> str:
    """An operating-system error as one line: the path it is about (`path`, else the error's
    own) and the cause in words."""
    where = path if path is not None else e.filename
    return f"{where}: {os_cause(e)}" if where is not None else os_cause(e)


def cannot_write(folder) -> str | None:
    """Why nothing can be created in `folder` (the nearest existing one above it if it does
    not exist yet), or None if something can: checked before the work, not after it."""
    import os
    from pathlib import Path
    p = Path(folder)
    while not p.exists() and p != p.parent:
        p = p.parent
    if not p.is_dir():
        return f"{p} is not a folder"
    if os.access(p, os.W_OK | os.X_OK):
        return None
    try:
        ro = bool(os.statvfs(p).f_flag & os.ST_RDONLY)
    except OSError:
        ro = False
    return f"{p}: {_CAUSES[errno.EROFS] if ro else _CAUSES[errno.EACCES]}"


def main() -> None:
    """The `swarmlog` console script. Ctrl-C while the command is still loading (importing its
    libraries) ends it as quietly as Ctrl-C later does: one line, exit 130."""
    from swarmlog.interrupts import install
    install()
    try:
        from swarmlog.cli import run
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        raise SystemExit(EXIT_INTERRUPTED) from None
    run()


def console() -> None:
    """The installed `swarmlog` command: `main()`, then the process ends without the
    interpreter's teardown of every module it loaded (0.1-0.15 s of a 1 s `record`, numba's and
    LLVM's mostly). Nothing is cut short: every command has closed what it wrote by the time
    it returns; other threads are waited for and the exit handlers run (the sweep's workers,
    logging, finalizers), stdout and stderr are flushed, as the interpreter's own exit does."""
    import atexit
    import os
    import threading
    try:
        main()
        code = 0
    except SystemExit as e:
        code = e.code
    if code is None:
        code = 0
    elif not isinstance(code, int):  # sys.exit("message"): the message, exit 1
        print(code, file=sys.stderr)
        code = 1
    for t in threading.enumerate():
        if t is not threading.main_thread() and not t.daemon:
            t.join()
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe: nothing left to say there
            pass
    os._exit(code)

