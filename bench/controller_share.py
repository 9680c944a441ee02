"""What the controller's decisions cost within a tick: each window run twice in turn, as it is
and with the controller's `decide` made free.

Usage: python bench/controller_share.py [--sizes 20,200,1000] [--rounds 2]

A first pass records the result of every decision of the window (decide is a pure function of
the robot's memory and its observation, and the run is deterministic); the timed free run then
hands those results back in order instead of deciding, so it is the same run (checked: the same
poses and states at the end) at the cost of the engine, its compiled passes, pymunk and the
seam's per-decision observation and effects alone. Printed per size: us per robot-tick as it is
and with decide free, their difference (the controller's share), and decisions a tick. The
windows are bench/sim_speed.py's (the thesis run: its first 3,000 ticks), stepped as it steps
them (through sim/core/driver.py `drive`).
"""

from __future__ import annotations

import argparse
import gc
import time

import numpy as np
from sim_speed import drive_window, warm, window_sim

WINDOWS = {20: 3000, 200: 1000, 1000: 300, 2000: 200}


def _capture(n: int, ticks: int) -> tuple[list, tuple[np.ndarray, np.ndarray]]:
    sim = window_sim(n)
    results, decide = [], sim.controller.decide

    def kept(m, o, p):
        r = decide(m, o, p)
        results.append(r)
        return r

    sim.controller.decide = kept
    for _ in range(ticks):
        sim.step()
    return results, (sim.physics.read()[0].copy(), sim.robots.state.copy())


def _timed(n: int, ticks: int, results: list | None) -> tuple[float, tuple[np.ndarray, np.ndarray]]:
    sim = window_sim(n)
    if results is not None:
        given = iter(results)
        sim.controller.decide = lambda m, o, p: next(given)
    t0 = time.process_time()
    drive_window(sim, ticks)
    us = (time.process_time() - t0) / ticks / n * 1e6
    return us, (sim.physics.read()[0], sim.robots.state)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="20,200,1000")
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    warm()
    print(f"{'N':>6} {'ticks':>6} {'us/rt':>7} {'decide free':>12} {'controller':>11} {'decisions/tick':>15}")
    for n in (int(s) for s in args.sizes.split(",")):
        ticks = WINDOWS.get(n, 300)
        results, end = _capture(n, ticks)
        gc.collect()
        gc.freeze()  # the kept results: out of the collector's way in the timed runs
        for _ in range(args.rounds):
            plain, a = _timed(n, ticks, None)
            free, b = _timed(n, ticks, results)
            if not all(np.array_equal(x, y) for x, y in zip(a + b, end + end, strict=True)):
                raise SystemExit(f"N={n}: the free run is not the same run")
            print(f"{n:>6} {ticks:>6} {plain:>7.2f} {free:>12.2f} {plain - free:>11.2f} "
                  f"{len(results) / ticks:>15.1f}", flush=True)
        gc.unfreeze()


if __name__ == "__main__":
    main()
