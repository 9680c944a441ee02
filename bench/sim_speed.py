"""Simulator speed for N = 20, 200, 1,000, 10,000, against pymunk's own step in the same run.

Usage: python bench/sim_speed.py [--ticks T] [--sizes 20,200,1000,10000]

For each N it runs the scaled thesis world (data/scenarios/scaled.toml; N = 20 is the thesis
arena) for T ticks after a short warm-up and prints: simulated seconds per wall second (x real
time), microseconds per robot-tick, the microseconds per robot-tick of a bare pymunk space with
the same bodies stepped the same way (the baseline), and the ratio of the two. Ratios hold across
machines; absolute figures drift.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from swarmlog.sim import Simulation, load_config
from swarmlog.sim.config import DATA_DIR
from swarmlog.sim.world.physics import Physics


def baseline_us_per_rt(sim: Simulation, ticks: int) -> float:
    """pymunk alone: the same bodies at their current poses, velocities set and stepped."""
    pos, theta = sim.physics.read()
    ph = Physics(pos, sim.world.side, sim.cfg.robots.radius, sim.dt, sim.cfg.run.physics_substeps)
    rng = np.random.default_rng(0)
    v = np.full(sim.n, sim.vmax)
    w = rng.uniform(-1, 1, sim.n)
    t0 = time.perf_counter()
    vel = ph.velocities
    for _ in range(ticks):
        _, th = ph.read()
        vel[: sim.n, 0] = v * np.cos(th)
        vel[: sim.n, 1] = v * np.sin(th)
        vel[: sim.n, 2] = w
        ph.apply_velocities()
        ph.step()
    return (time.perf_counter() - t0) / ticks / sim.n * 1e6


def measure(n: int, ticks: int, warmup: int) -> dict:
    path = None if n == 20 else DATA_DIR / "scenarios" / "scaled.toml"
    cfg = load_config(path, [f"robots.count={n}"], seed=0)
    sim = Simulation(cfg)
    for _ in range(warmup):
        sim.step()
    t0 = time.perf_counter()
    done = 0
    for _ in range(ticks):
        if sim.done:
            break
        sim.step()
        done += 1
    wall = time.perf_counter() - t0
    us_rt = wall / done / n * 1e6
    base = baseline_us_per_rt(sim, max(20, min(done, 400)))
    return {"n": n, "ticks": done, "rt": done * sim.dt / wall, "us_rt": us_rt, "base": base,
            "ratio": us_rt / base}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="20,200,1000,10000")
    ap.add_argument("--ticks", type=int, default=0, help="ticks per size (default: by size)")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    print(f"{'N':>6} {'ticks':>6} {'x real time':>12} {'us/robot-tick':>14} {'pymunk us/rt':>13} {'ratio':>7}")
    rows = []
    for n in sizes:
        ticks = args.ticks or {20: 3000, 200: 600, 1000: 200, 10000: 40}.get(n, 100)
        r = measure(n, ticks, warmup=max(5, ticks // 10))
        rows.append(r)
        print(f"{r['n']:>6} {r['ticks']:>6} {r['rt']:>12.1f} {r['us_rt']:>14.2f} {r['base']:>13.3f} {r['ratio']:>7.1f}")
    by = {r["n"]: r for r in rows}
    if 200 in by and 10000 in by:
        print(f"us/robot-tick N=10000 vs N=200: {by[10000]['us_rt'] / by[200]['us_rt']:.2f}x (target <= 2)")


if __name__ == "__main__":
    main()
