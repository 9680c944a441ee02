"""Where a Rerun stream goes: an .rrd file, memory, a running viewer, a served web viewer, or a
spawned viewer (when there is a display)."""

from __future__ import annotations

import os
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

from swarmlog import SwarmlogError

APP_ID = "swarmlog"


def open_stream(recording_id: str, bp: rrb.Blueprint, save: str | Path | None = None,
                serve: bool = False, connect: str | None = None, memory: bool = False,
                on_serving=None) -> rr.RecordingStream:
    stream = rr.RecordingStream(APP_ID, recording_id=recording_id, send_properties=False)
    if memory:
        stream.memory_recording()
    elif save is not None:
        save = Path(save)
        if not save.parent.exists():
            raise SwarmlogError(f"{save.parent}: no such directory")
        stream.save(str(save), default_blueprint=bp)
    elif connect is not None:
        stream.connect_grpc(connect, default_blueprint=bp)
    elif serve:
        try:
            url = stream.serve_grpc(default_blueprint=bp)
            rr.serve_web_viewer(connect_to=url, open_browser=False)
        except RuntimeError as e:  # a port in use: another viewer or replay serving
            why = str(e).splitlines()[0]
            if "in use" in why:
                port = why.rsplit(":", 1)[-1].rstrip(")")
                why = f"port {port} is in use (another viewer or replay serving?)"
            raise SwarmlogError(f"--serve: {why}") from None
        if on_serving:
            on_serving(url)
    else:
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise SwarmlogError("no display to spawn a viewer on: use --save out.rrd, --serve or --connect ADDR")
        stream.spawn(default_blueprint=bp)
    return stream
