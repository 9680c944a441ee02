"""Simulator speed for N = 20, 200, 1,000, 2,000 (and 10,000), against pymunk's own step in the
same run.

Usage: python bench/sim_speed.py [--sizes 20,200,1000,2000] [--ticks T]

The windows of issue #23: the thesis world (N = 20) over a whole run; the scaled thesis world
(data/scenarios/scaled.toml) over its first 100 s at N = 200, 30 s at N = 1,000, 20 s at
N = 2,000, and a whole run at N = 10,000 (add it to --sizes: several minutes). Every run starts
at tick 0, after a thesis run and a tiled world's first ticks have loaded every compiled kernel
the windows use (earlier, five were still loading inside the first two windows). Printed: simulated
seconds per wall second (x real time), microseconds per robot-tick, the microseconds per
robot-tick of a bare pymunk space with the same bodies stepped the same way (the baseline), and
the ratio of the two, and how the run ended (a whole run's outcome; `(window)` for a window).
Ratios hold across machines; absolute figures drift. No recording is written: this is the
tick alone, stepped by the loop that steps every run (sim/core/driver.py `drive`, as `swarmlog
record` and `sweep` step theirs) with no observer but the one that ends a window.
"""

from __future__ import annotations

import argparse
import threading
import time

import numpy as np

from swarmlog.sim import Simulation, load_config
from swarmlog.sim.config import DATA_DIR

try:
    from swarmlog.sim.core.driver import drive
    from swarmlog.sim.world.physics import Physics
except ImportError:  # a tree from before sim/core/ and sim/world/ (the code #23 was filed on),
    # timed from this file by bench/sim_pairs.py: its own step in a plain loop (drive_window)
    drive = None
    from swarmlog.sim.physics import Physics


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


WINDOWS = {20: None, 200: 1000, 1000: 300, 2000: 200, 10000: None}  # ticks; None: the whole run


def window_sim(n: int) -> Simulation:
    """The run a window of size n times: the thesis world at N = 20, the scaled world else."""
    path = None if n == 20 else DATA_DIR / "scenarios" / "scaled.toml"
    return Simulation(load_config(path, [f"robots.count={n}"], seed=0))


def warm() -> None:
    """Load every compiled kernel a window uses (numba's cache, some 6 ms each) before anything
    is timed: the thesis run whole (messages, followers, home slots) and a tiled world's first
    ticks (its many stations). Twenty ticks of a small world left five kernels to load inside
    the first windows."""
    for n, ticks in ((20, 10**9), (200, 50)):
        sim = window_sim(n)
        for _ in range(ticks):
            if sim.done:
                break
            sim.step()


def drive_window(sim: Simulation, ticks: int) -> int:
    """Step `sim` through `drive` (the loop every command steps a run with) for its first
    `ticks` ticks, or to its end; returns the ticks stepped. In a tree without that loop, its
    own `step` in a plain loop, as its commands stepped it."""
    if drive is None:
        done = 0
        while not sim.done and done < ticks:
            sim.step()
            done += 1
        return done
    stop = threading.Event()

    def window(out) -> None:  # the window's last tick: drive stops before the next
        if out.tick + 1 >= ticks:
            stop.set()

    return drive(sim, [window], stop).ticks


def measure(n: int, ticks: int) -> dict:
    sim = window_sim(n)
    t0 = time.perf_counter()
    done = drive_window(sim, ticks)
    wall = time.perf_counter() - t0
    us_rt = wall / done / n * 1e6
    base = baseline_us_per_rt(sim, max(20, min(done, 400)))
    return {"n": n, "ticks": done, "rt": done * sim.dt / wall, "us_rt": us_rt, "base": base,
            "ratio": us_rt / base, "outcome": sim.outcome or "(window)"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="20,200,1000,2000")
    ap.add_argument("--ticks", type=int, default=0, help="ticks per size (default: issue #23's windows)")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    warm()
    print(f"{'N':>6} {'ticks':>6} {'x real time':>12} {'us/robot-tick':>14} {'pymunk us/rt':>13} "
          f"{'ratio':>7}  outcome")
    rows = []
    for n in sizes:
        ticks = args.ticks or WINDOWS.get(n) or 10**9
        r = measure(n, ticks)
        rows.append(r)
        print(f"{r['n']:>6} {r['ticks']:>6} {r['rt']:>12.1f} {r['us_rt']:>14.2f} {r['base']:>13.3f} "
              f"{r['ratio']:>7.1f}  {r['outcome']}")
    by = {r["n"]: r for r in rows}
    if 1000 in by and 10000 in by:
        print(f"us/robot-tick N=10000 vs N=1000: {by[10000]['us_rt'] / by[1000]['us_rt']:.2f}x (target <= 1.5)")


if __name__ == "__main__":
    main()
