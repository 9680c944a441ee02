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


def describe_os_error(e: OSError, path: object = None) -> str:
    """An operating-system error as one line: the path it is about and the cause in words."""
    where = e.filename if e.filename is not None else path
    cause = _CAUSES.get(e.errno, e.strerror or str(e))
    return f"{where}: {cause}" if where is not None else cause


def main() -> None:
    """The `swarmlog` console script. Ctrl-C while the command is still loading (importing its
    libraries) ends it as quietly as Ctrl-C later does: one line, exit 130."""
    try:
        from swarmlog.cli import run
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        raise SystemExit(EXIT_INTERRUPTED) from None
    run()
