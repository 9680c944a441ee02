"""Metrics speed: all metrics of one thesis-default recording vs its plain decode; a folder of
50 recordings on 2 processes, and what that implies for the 540-run thesis grid.

Usage: python bench/metrics_speed.py [--runs 50]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from swarmlog.metrics import compute, measure
from swarmlog.recorder.reader import open_recording
from swarmlog.session import record
from swarmlog.sim import load_config


def _rec(args):
    seed, path = args
    record(load_config(None, seed=seed), path)


def decode(path: Path) -> float:
    t0 = time.perf_counter()
    rec = open_recording(path)
    rec.robot_arrays(), rec.events(), rec.messages(), rec.fsm()
    return time.perf_counter() - t0


def metrics(path: Path) -> float:
    t0 = time.perf_counter()
    compute(open_recording(path))
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=50)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        with ProcessPoolExecutor(2) as ex:
            list(ex.map(_rec, [(s, tmp / f"run{s:03d}.mcap") for s in range(args.runs)]))
        one = tmp / "run000.mcap"
        t_dec = min(decode(one) for _ in range(5))
        t_met = min(metrics(one) for _ in range(5))
        print(f"one thesis-default recording: decode {t_dec * 1e3:.1f} ms, all metrics "
              f"{t_met * 1e3:.1f} ms, ratio {t_met / t_dec:.2f} (target <= 1.5)")
        t0 = time.perf_counter()
        m = measure([tmp], jobs=2)
        wall = time.perf_counter() - t0
        assert m.runs.height == args.runs and not m.errors
        print(f"{args.runs} recordings on 2 processes: {wall:.2f} s ({args.runs / wall:.1f} per s); "
              f"540 would take about {540 * wall / args.runs:.0f} s (target <= 60 s)")


if __name__ == "__main__":
    main()
