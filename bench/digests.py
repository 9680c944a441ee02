"""The sha256 of the named recordings that a behaviour-keeping change must leave unchanged.

Usage: python bench/digests.py [--set thesis|seam|speed|all|features] [--out digests.txt] [--check digests.txt]

Each named run is recorded (as `swarmlog record` writes it) into a temporary folder and its
file hashed. The sets:
  thesis  the thesis default, seeds 0-9
  seam    the thesis default, seeds 0-2, and the scaled world N=200 (whole runs)
  speed   thesis seeds 0-9, scaled N=200 and N=1,000 whole runs, and N=10,000 to 150 s
          (its first 1,500 ticks; the recording ends there as a timeout)
  all     the same 13 (#23's list)
  features  15 thesis-world runs through what the 13 do not reach: energy robots (fixed and
          dynamic), dynamic exchange, answer=every, multi-collect, recovery with a drain fault,
          no persistence, the threshold controller, N=200 with energy robots, nav alg2,
          strategy 0, radio loss 0.1 / 0.3 / 0.5, a mute fault (whole runs, seed 0)
bench/digests-main.txt holds the digests of both lists.
The kernels run as the CLI runs them: compiled ahead of time (swarmlog/aot.py, built first if
need be), or through numba's JIT with SWARMLOG_AOT=off; the bytes must be the same both ways.
`--check FILE` compares with a file this script wrote before and exits 1 on any difference.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
import tempfile
import time
from pathlib import Path

from swarmlog import aot

RUNS = {
    **{f"thesis-s{s}": (None, [], s) for s in range(10)},
    "scaled-n200": ("scaled", ["robots.count=200"], 0),
    "scaled-n1000": ("scaled", ["robots.count=1000"], 0),
    "scaled-n10000-150s": ("scaled", ["robots.count=10000", "run.time_limit=150"], 0),
}
FEATURES = {
    "energy-fixed": (None, ["chargers.count=2", 'chargers.mode="fixed"'], 0),
    "energy-dynamic": (None, ["chargers.count=2", 'chargers.mode="dynamic"'], 0),
    "exchange-dynamic": (None, ['task.exchange="dynamic"'], 0),
    "answer-every": (None, ['task.answer="every"'], 0),
    "multi-collect": (None, ["task.multi_collect=true"], 0),
    "recovery": (None, ["recovery.enabled=true",
                        'faults=[{robot=3, kind="drain", start=20.0, factor=40.0}]'], 0),
    "no-persist": (None, ["comm.persist=false"], 0),
    "threshold": ("threshold", [], 0),
    "n200-energy": ("scaled", ["robots.count=200", "chargers.count=4"], 0),
    "alg2": (None, ['nav.mode="alg2"'], 0),
    "strategy0": (None, ["task.strategy=0"], 0),
    "loss10": (None, ["comm.loss=0.1"], 0),
    "loss30": (None, ["comm.loss=0.3"], 0),
    "loss50": (None, ["comm.loss=0.5"], 0),
    "mute": (None, ['faults=[{robot=2, kind="mute", start=30.0}]'], 0),
}
SETS = {
    "thesis": [f"thesis-s{s}" for s in range(10)],
    "seam": ["thesis-s0", "thesis-s1", "thesis-s2", "scaled-n200"],
    "speed": list(RUNS),
    "all": list(RUNS),
    "features": list(FEATURES),
}
NAMED = {**RUNS, **FEATURES}


def digest(name: str, folder: Path) -> tuple[str, str, float]:
    from swarmlog.session import record  # (after main's aot.ensure: the kernels' kind is
    from swarmlog.sim.config import load_config  # set when they are first imported)
    scenario, overrides, seed = NAMED[name]
    cfg = load_config(scenario, overrides, seed)
    path = folder / f"{name}.mcap"
    t0 = time.perf_counter()
    res = record(cfg, path, force=True)
    wall = time.perf_counter() - t0
    h = hashlib.sha256(path.read_bytes()).hexdigest()
    path.unlink()
    return h, res.outcome, wall


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--set", default="seam", choices=sorted(SETS))
    ap.add_argument("--out", type=Path)
    ap.add_argument("--check", type=Path)
    args = ap.parse_args()
    aot.ensure(say=print)  # the kernels as `swarmlog record` runs them (SWARMLOG_AOT=off: numba's)
    want = {}
    if args.check:
        for line in args.check.read_text().splitlines():
            if line.strip():
                name, h = line.split()[:2]
                want[name] = h
    lines, bad = [], 0
    with tempfile.TemporaryDirectory() as tmp:
        for name in SETS[args.set]:
            h, outcome, wall = digest(name, Path(tmp))
            mark = ""
            if name in want:
                mark = "same" if want[name] == h else "DIFFERENT"
                bad += want[name] != h
            lines.append(f"{name} {h}")
            print(f"{name:<20} {h}  {outcome:<10} {wall:6.1f} s  {mark}", flush=True)
    if args.out:
        args.out.write_text("\n".join(lines) + "\n")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
