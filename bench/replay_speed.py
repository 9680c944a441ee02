"""Replay speed: a thesis-default recording to .rrd, against decoding the same file in the run.

Usage: python bench/replay_speed.py

Prints the replay time (open + decode + send to an .rrd), the plain decode time, their ratio,
and seconds per million robot-ticks (target: a thesis-default run to .rrd in <= 2 s).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from swarmlog.recorder.reader import open_recording
from swarmlog.replay import replay
from swarmlog.session import record
from swarmlog.sim import load_config


def main() -> None:
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        res = record(load_config(None), tmp / "thesis.mcap")
        decode = []
        for _ in range(3):
            t0 = time.perf_counter()
            rec = open_recording(res.path)
            rec.robot_arrays(), rec.events(), rec.messages(), rec.fsm()
            decode.append(time.perf_counter() - t0)
        rep = []
        for k in range(3):
            t0 = time.perf_counter()
            replay(res.path, save=tmp / f"r{k}.rrd")
            rep.append(time.perf_counter() - t0)
        rt = res.ticks * 20
        print(f"thesis default: {res.ticks} ticks x 20 robots = {rt:,} robot-ticks")
        print(f"decode {min(decode):.3f} s, replay to .rrd {min(rep):.3f} s "
              f"(ratio {min(rep) / min(decode):.1f}), {min(rep) / rt * 1e6:.2f} s per million robot-ticks, "
              f".rrd {(tmp / 'r0.rrd').stat().st_size:,} bytes")


if __name__ == "__main__":
    main()
