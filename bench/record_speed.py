"""Recording overhead, size, and decode speed, each against a baseline measured in the same run.

Usage: python bench/record_speed.py [--sizes 20,200,1000]

Per N (the thesis world at N=20, the scaled world above), for the same ticks:
- overhead: wall time of simulate+record / wall time of simulate alone (target <= 1.25 at N=20);
- bytes per robot-tick of the MCAP file (target <= 20);
- decode: opening the file and reading the robot-state channel into (ticks, robots) arrays of
  x, y, theta, battery, buffer and state / reading the same six arrays from a raw float32
  .npy file (target <= 2 at N >= 200).
With --live, also: recording with live streaming to a Rerun memory sink / recording without
(target <= 1.3 at N = 20).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from swarmlog.recorder.reader import open_recording
from swarmlog.recorder.schema import ROBOT_ARRAYS
from swarmlog.recorder.writer import RecordingWriter
from swarmlog.sim import Simulation, load_config
from swarmlog.sim.config import DATA_DIR


def _cfg(n: int):
    path = None if n == 20 else DATA_DIR / "scenarios" / "scaled.toml"
    return load_config(path, [f"robots.count={n}"], seed=0)


def sim_only(n: int, ticks: int) -> float:
    sim = Simulation(_cfg(n))
    t0 = time.perf_counter()
    for _ in range(ticks):
        if sim.done:
            break
        sim.step()
    return time.perf_counter() - t0


def sim_record(n: int, ticks: int, path: Path) -> tuple[float, int]:
    cfg = _cfg(n)
    sim = Simulation(cfg)
    t0 = time.perf_counter()
    done = 0
    with RecordingWriter(path, cfg, sim.world, sim.controller) as w:
        for _ in range(ticks):
            if sim.done:
                break
            w.write_tick(sim.step())
            done += 1
        w.finish(sim.outcome or "interrupted", done - 1)
    return time.perf_counter() - t0, done


def decode_vs_npy(path: Path, tmp: Path, reps: int = 7) -> tuple[float, float]:
    """Open + decode the robot-state channel, and np.load of the same six arrays (float32,
    saved once), interleaved under the same conditions; best of `reps` each."""
    a = open_recording(path).robot_arrays()
    raw = np.stack([a[k].astype(np.float32) for k in ROBOT_ARRAYS])
    np.save(tmp / "raw.npy", raw)
    del a, raw
    t_dec = t_npy = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        a = open_recording(path).robot_arrays()
        t1 = time.perf_counter()
        back = np.load(tmp / "raw.npy")
        t2 = time.perf_counter()
        assert back.shape[1:] == a["x"].shape
        t_dec, t_npy = min(t_dec, t1 - t0), min(t_npy, t2 - t1)
        del a, back
    return t_dec, t_npy


def live_ratio(tmp: Path) -> tuple[float, float]:
    from swarmlog.replay.live import LiveObserver, live_stream
    from swarmlog.session import record
    cfg = _cfg(20)

    def plain():
        t0 = time.perf_counter()
        record(cfg, tmp / "p.mcap", force=True)
        return time.perf_counter() - t0

    def live():
        stream = live_stream("bench", memory=True)
        t0 = time.perf_counter()
        record(cfg, tmp / "l.mcap", force=True, attach=[lambda w: LiveObserver(stream, w)])
        return time.perf_counter() - t0
    a = b = float("inf")
    for _ in range(5):  # interleaved, best of 5 each
        a, b = min(a, plain()), min(b, live())
    return a, b


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="20,200,1000")
    ap.add_argument("--live", action="store_true", help="add the live-streaming row (N=20)")
    args = ap.parse_args()
    print(f"{'N':>6} {'ticks':>6} {'overhead':>9} {'x real time':>12} {'B/robot-tick':>13} "
          f"{'decode ms':>10} {'npy ms':>8} {'decode/npy':>11}")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for n in [int(s) for s in args.sizes.split(",")]:
            ticks = {20: 4000, 200: 1500, 1000: 400}.get(n, 200)
            base, wall = float("inf"), (float("inf"), 0)
            for _ in range(3):  # interleaved, best of 3 each: the machine's noise hits both
                base = min(base, sim_only(n, ticks))
                wall = min(wall, sim_record(n, ticks, tmp / "r.mcap"), key=lambda r: r[0])
            wall, done = wall
            size = (tmp / "r.mcap").stat().st_size
            t_dec, t_npy = decode_vs_npy(tmp / "r.mcap", tmp)
            print(f"{n:>6} {done:>6} {wall / base:>9.2f} {done * 0.1 / wall:>12.1f} "
                  f"{size / (done * n):>13.2f} {t_dec * 1e3:>10.1f} {t_npy * 1e3:>8.2f} {t_dec / t_npy:>11.1f}")
        if args.live:
            a, b = live_ratio(tmp)
            print(f"--live at N=20 (thesis run, memory sink): {b:.2f} s vs {a:.2f} s without, ratio {b / a:.2f}")


if __name__ == "__main__":
    main()
