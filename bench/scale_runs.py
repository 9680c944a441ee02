"""Scaled worlds that must finish: one recorded run per N, and `swarmlog metrics` on its file.

Usage: python bench/scale_runs.py [--sizes 200,1000,10000] [--seed 0] [--keep DIR]

For each N it records data/scenarios/scaled.toml (seed 0, time limit 3,600 s) in a fresh
process and prints: outcome, simulated time to completion, wall time, x real time, units
deposited of the total, stuck events per robot-hour, the file's size, and the peak resident
memory of the recording process and of a `swarmlog metrics` process reading the file. A speed
counts only from a run that completed.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from swarmlog.sim.config import DATA_DIR

RECORD = """
import json, resource, sys, time
from swarmlog.session import record
from swarmlog.sim import load_config
cfg = load_config(sys.argv[1], [f"robots.count={sys.argv[2]}"], seed=int(sys.argv[3]))
t0 = time.perf_counter()
res = record(cfg, sys.argv[4], force=True)
c = res.counters
print(json.dumps({"outcome": res.outcome, "sim_s": res.sim_seconds, "wall_s": time.perf_counter() - t0,
                  "deposited": int(c.deposits_by_robot.sum()), "blobs": int(cfg.world.blobs),
                  "stuck": int(c.stuck), "dead": int(c.dead), "size": res.size,
                  "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""

METRICS = """
import json, resource, sys, time
from swarmlog.metrics import compute
from swarmlog.recorder.reader import open_recording
t0 = time.perf_counter()
m = compute(open_recording(sys.argv[1]))
print(json.dumps({"wall_s": time.perf_counter() - t0, "units": m.per_run["units_deposited"],
                  "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def _child(code: str, *args: str) -> dict:
    out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"child failed: {out.stderr.strip().splitlines()[-1:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="200,1000,10000")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--keep", type=Path, help="keep the recordings in this folder")
    args = ap.parse_args()
    scenario = str(DATA_DIR / "scenarios" / "scaled.toml")
    print(f"{'N':>6} {'outcome':>10} {'sim s':>8} {'wall s':>8} {'x real':>7} {'deposited':>13} "
          f"{'stuck/robot-h':>13} {'dead':>5} {'file MB':>8} {'run MB':>7} {'metrics s':>9} {'metrics MB':>10}")
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        for n in [int(s) for s in args.sizes.split(",")]:
            path = folder / f"scaled-{n}-s{args.seed}.mcap"
            r = _child(RECORD, scenario, str(n), str(args.seed), str(path))
            m = _child(METRICS, str(path))
            robot_h = n * r["sim_s"] / 3600
            print(f"{n:>6} {r['outcome']:>10} {r['sim_s']:>8.1f} {r['wall_s']:>8.1f} "
                  f"{r['sim_s'] / r['wall_s']:>7.1f} {r['deposited']:>6} of {r['blobs']:<5} "
                  f"{r['stuck'] / robot_h:>13.1f} {r['dead']:>5} {r['size'] / 1e6:>8.1f} "
                  f"{r['peak_mb']:>7.0f} {m['wall_s']:>9.1f} {m['peak_mb']:>10.0f}", flush=True)
            assert m["units"] == r["deposited"], "metrics from the file disagree with the run"


if __name__ == "__main__":
    main()
