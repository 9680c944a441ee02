"""Where a replay goes: an .rrd file, a spawned viewer, a served web viewer, or a running one."""

from __future__ import annotations

import os
from pathlib import Path

import rerun as rr

from swarmlog import SwarmlogError
from swarmlog.recorder.reader import open_recording
from swarmlog.replay.entities import Playback, ReplayOptions, blueprint, send_recording

APP_ID = "swarmlog"


def _stream(rec) -> rr.RecordingStream:
    rid = f"{rec.config_record['config_hash']}-s{rec.seed}"
    return rr.RecordingStream(APP_ID, recording_id=rid, send_properties=False)


def replay(path: str | Path, save: str | Path | None = None, serve: bool = False,
           connect: str | None = None, opts: ReplayOptions | None = None,
           on_serving=None, playback: Playback | None = None) -> dict:
    """Replay `path`. Exactly one of save / serve / connect, or none to spawn a viewer."""
    opts = opts or ReplayOptions()
    rec = open_recording(path)
    stream = _stream(rec)
    pb = playback or Playback()
    if pb.start is not None and pb.end is None:
        pb = Playback(pb.rate, pb.loop, pb.paused, pb.start, rec.duration, pb.follow)
    bp = blueprint(pb)
    if save is not None:
        save = Path(save)
        if not save.parent.exists():
            raise SwarmlogError(f"{save.parent}: no such directory")
        stream.save(str(save), default_blueprint=bp)
    elif connect is not None:
        stream.connect_grpc(connect, default_blueprint=bp)
    elif serve:
        url = stream.serve_grpc(default_blueprint=bp)
        rr.serve_web_viewer(connect_to=url, open_browser=False)
        if on_serving:
            on_serving(url)
    else:
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise SwarmlogError("no display to spawn a viewer on: use --save out.rrd, --serve or --connect")
        stream.spawn(default_blueprint=bp)
    try:
        info = send_recording(stream, rec, opts)
    except ValueError as e:
        raise SwarmlogError(str(e)) from None
    stream.flush()
    if save is not None or connect is not None:
        stream.disconnect()
    info.update(complete=rec.complete, problem=rec.problem)
    return info
