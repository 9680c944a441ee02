"""The sha256 of the named recordings that a behaviour-keeping change must leave unchanged.

Usage: python bench/digests.py [--set thesis|seam|speed|all] [--out digests.txt] [--check digests.txt]

Each named run is recorded (as `swarmlog record` writes it) into a temporary folder and its
file hashed. The sets:
  thesis  the thesis default, seeds 0-9
  seam    the thesis default, seeds 0-2, and the scaled world N=200 (whole runs)
  speed   thesis seeds 0-9, scaled N=200 and N=1,000 whole runs, and N=10,000 to 150 s
          (its first 1,500 ticks; the recording ends there as a timeout)
`--check FILE` compares with a file this script wrote before and exits 1 on any difference.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
import tempfile
import time
from pathlib import Path

from swarmlog.session import record
from swarmlog.sim.config import load_config

RUNS = {
    **{f"thesis-s{s}": (None, [], s) for s in range(10)},
    "scaled-n200": ("scaled", ["robots.count=200"], 0),
    "scaled-n1000": ("scaled", ["robots.count=1000"], 0),
    "scaled-n10000-150s": ("scaled", ["robots.count=10000", "run.time_limit=150"], 0),
}
SETS = {
    "thesis": [f"thesis-s{s}" for s in range(10)],
    "seam": ["thesis-s0", "thesis-s1", "thesis-s2", "scaled-n200"],
    "speed": list(RUNS),
}
SETS["all"] = list(RUNS)


def digest(name: str, folder: Path) -> tuple[str, str, float]:
    scenario, overrides, seed = RUNS[name]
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
