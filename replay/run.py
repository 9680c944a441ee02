"""Where a replay goes: an .rrd file, a spawned viewer, a served web viewer, or a running one."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from swarmlog import SwarmlogError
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
    stream = open_stream(f"{rec.config_record['config_hash']}-s{rec.seed}", bp, save=save,
                         serve=serve, connect=connect, on_serving=on_serving)
    try:
        info = send_recording(stream, rec, opts)
    except ValueError as e:
        raise SwarmlogError(str(e)) from None
    stream.flush()
    if save is not None or connect is not None:
        stream.disconnect()
    info.update(complete=rec.complete, problem=rec.problem)
    return info
