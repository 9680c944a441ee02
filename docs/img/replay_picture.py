"""Take the README's replay picture: a headless Rerun viewer (no window, so none of the
viewer's environment toasts), the replay opened, the playhead set, the top bar (where the
viewer flags its environment: software rasterizer, Docker) and the blueprint and selection
panels hidden, a screenshot saved.

    swarmlog record -o thesis.mcap --force
    swarmlog replay thesis.mcap --save pic.rrd --from 150 --paused
    WGPU_BACKEND=vulkan python docs/img/replay_picture.py pic.rrd docs/img/replay.png --at 210

Needs a Vulkan adapter; without a GPU, Mesa's lavapipe (apt: mesa-vulkan-drivers) does.
Uses rerun.experimental.ViewerClient (rerun-sdk 0.41; experimental, may move).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from rerun.experimental import ViewerClient


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rrd", type=Path)
    ap.add_argument("png", type=Path)
    ap.add_argument("--at", type=float, default=210.0, help="sim_time of the picture, s")
    ap.add_argument("--settle", type=float, default=8.0, help="seconds to let the viewer draw")
    ap.add_argument("--port", type=int, default=9877)
    a = ap.parse_args()
    viewer = ViewerClient.spawn(headless=True, hide_welcome_screen=True, port=a.port)
    try:
        viewer.open(str(a.rrd.resolve()))
        time.sleep(a.settle)
        for command in ("ui.toggle_top_panel", "ui.toggle_blueprint_panel", "ui.toggle_selection_panel"):
            viewer.run_command(command)
        viewer.set_time("sim_time", duration=a.at, play_state="paused")
        time.sleep(a.settle)
        viewer.save_screenshot(str(a.png.resolve()))
    finally:
        viewer.quit()
    print(f"{a.png}: the replay at {a.at:g} s")


if __name__ == "__main__":
    main()
