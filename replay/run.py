"""Where a replay goes: an .rrd file, a spawned viewer, a served web viewer, or a running one."""

from __future__ import annotations

import dataclasses
import errno
import os
from pathlib import Path

from swarmlog import SwarmlogError, cannot_write, describe_os_error, os_cause
from swarmlog.recorder.reader import open_recording
from swarmlog.replay.entities import Playback, ReplayOptions, blueprint, send_recording
from swarmlog.replay.sink import open_stream


def replay(path: str | Path, save: str | Path | None = None, serve: bool = False,
           connect: str | None = None, opts: ReplayOptions | None = None,
           on_serving=None, playback: Playback | None = None) -> dict:
    """Replay `path`. Exactly one of save / serve / connect, or none to spawn a viewer."""
    opts = opts or ReplayOptions()
    rec = open_recording(path)
    pb = playback or Playback()
    if pb.start is not None and pb.end is None:
        pb = dataclasses.replace(pb, end=rec.duration)
    bp = blueprint(pb, follow=opts.follow, side=float(rec.world["side"]))
    final = Path(save) if save is not None else None
    part = final.with_name(final.name + ".part") if final is not None else None
    if part is not None:  # written beside its name, renamed once whole
        why = cannot_write(final.parent)
        if why:
            raise SwarmlogError(f"{final}: cannot write it ({why})")
        if _full(final.parent):  # (Rerun's file writer waits for ever on a disk with no room)
            raise SwarmlogError(f"{final}: cannot write it ({os_cause(OSError(errno.ENOSPC, ''))})")
        try:
            part.write_bytes(b"")
        except OSError as e:
            raise SwarmlogError(describe_os_error(e, final)) from None
    ok = False
    try:
        stream = open_stream(f"{rec.config_record['config_hash']}-s{rec.seed}", bp, save=part,
                             serve=serve, connect=connect, on_serving=on_serving)
        info = send_recording(stream, rec, opts)
        stream.flush()
        if save is not None or connect is not None:
            stream.disconnect()
        ok = True
    except ValueError as e:
        raise SwarmlogError(str(e)) from None
    except RuntimeError as e:  # Rerun's file writer: its thread died (a full disk, a lost file)
        if part is None:
            raise
        raise SwarmlogError(f"{final}: could not be written ({_why(part, e)})") from None
    finally:
        if part is not None and not ok:
            part.unlink(missing_ok=True)
    if part is not None:
        part.replace(final)
    info.update(complete=rec.complete, problem=rec.problem)
    return info


def _full(folder: Path) -> bool:
    try:
        st = os.statvfs(folder)
    except OSError:
        return False
    return st.f_bavail * st.f_frsize < MIN_FREE


MIN_FREE = 1 << 20  # bytes free on the disk an .rrd goes to, at the least


def _why(part: Path, err: RuntimeError) -> str:
    return os_cause(OSError(errno.ENOSPC, "")) if _full(part.parent) else str(err)
