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

`--floor` also prints what the free run spent inside the tick's compiled calls: pymunk's
(physics read, velocities, step) and the engine's kernels (poses, odometry, the radio's, the
wake scan, the tally, steering, the follow pass, progress), each call timed by a wrapper, and a
bare pymunk step of the same bodies (bench/sim_speed.py's baseline). `compiled` is the tick
with no Python at all, for this model (its sensing, field, radio and bookkeeping): the floor
of any engine that keeps these passes. `glue` is the rest of the free run: the engine's
Python around the calls and the seam's per-decision observation, effects and commit. The
wrappers add some 0.1 us a call, counted in `compiled`; the timed run is not the plain one.

`--kinds` also prints, per size, the decisions of the capture pass by kind (the state it
decided in, the causes of the moves it made, whether it had mail), each kind's count, its
microseconds a decision in place (timed in the tick, not in a loop of its own; the collector
off in that pass, so that a collection is not charged to the decision it fell in) and its share
of the decisions' time: which decisions a compiled controller would take first.
"""

from __future__ import annotations

import argparse
import gc
import sys
import time

import numpy as np
from sim_speed import baseline_us_per_rt, drive_window, warm, window_sim

from swarmlog import numba_setup

WINDOWS = {20: 3000, 200: 1000, 1000: 300, 2000: 200}


def capture(n: int, ticks: int, kinds: dict | None = None) -> tuple[list, tuple[np.ndarray, np.ndarray]]:
    """Every decision's result, in order, and the window's end (poses, states): the first
    `ticks` ticks, or the whole run. With `kinds`: each decision also timed, into
    kinds[kind] = [count, seconds] (_kind). (Stepped by sim_speed.drive_window, whose loop
    pauses the collector: no collection falls inside a decision.)"""
    sim = window_sim(n)
    results, decide = [], sim.controller.decide
    names, view, clock = sim.controller.vocabulary.state_names, sim.controller.view, time.perf_counter

    def kept(m, o, p):
        if kinds is None:
            r = decide(m, o, p)
        else:
            t0 = clock()
            r = decide(m, o, p)
            took = clock() - t0
            k = kinds.setdefault(_kind(names, view(m).state, o, r[1]), [0, 0.0])
            k[0] += 1
            k[1] += took
        results.append(r)
        return r

    sim.controller.decide = kept
    drive_window(sim, ticks)
    return results, (sim.physics.read()[0].copy(), sim.robots.state.copy())


def give(sim, results: list) -> None:
    """sim's controller answering each decision with the next of a capture's results."""
    given = iter(results)
    sim.controller.decide = lambda m, o, p: next(given)


def _kind(names, state: int, o, fx) -> str:
    """A decision's kind: its state, the causes of the moves it made, and "+mail" with an inbox."""
    causes = ",".join(c for _, _, c in fx.transitions)
    return f"{names[state]}[{causes}]{'+mail' if o.inbox else ''}"


def _print_kinds(kinds: dict, top: int = 10) -> None:
    total = sum(s for _, s in kinds.values()) or 1.0
    print(f"{'':>6} {'decisions':>10} {'us each':>8} {'share':>6}  kind (state[moves' causes])")
    for kind, (count, s) in sorted(kinds.items(), key=lambda kv: -kv[1][1])[:top]:
        print(f"{'':>6} {count:>10} {s / count * 1e6:>8.1f} {s / total:>6.1%}  {kind}")


def _timed(n: int, ticks: int, results: list | None) -> tuple[float, tuple[np.ndarray, np.ndarray]]:
    sim = window_sim(n)
    if results is not None:
        give(sim, results)
    t0 = time.process_time()
    drive_window(sim, ticks)
    us = (time.process_time() - t0) / ticks / n * 1e6
    return us, (sim.physics.read()[0], sim.robots.state)


class _Clock:
    """Seconds spent inside the calls it wraps."""

    def __init__(self) -> None:
        self.s = 0.0

    def wrap(self, fn):
        def timed(*a):
            t0 = time.perf_counter()
            try:
                return fn(*a)
            finally:
                self.s += time.perf_counter() - t0
        return timed


def _floor(n: int, ticks: int, results: list) -> tuple[float, float]:
    """The free run with every compiled call of the tick timed: (us per robot-tick inside
    them, a bare pymunk step's us per robot-tick)."""
    clock = _Clock()

    def bind(owner, slot, kernel, args):  # numba_setup.bind, the code it keeps timed
        fn = clock.wrap(numba_setup.bind(owner, slot, kernel, args))
        setattr(owner, slot, fn)
        return fn
    sim = window_sim(n)
    give(sim, results)
    ph = sim.physics
    for name in ("read", "apply_velocities", "step"):
        setattr(ph, name, clock.wrap(getattr(ph, name)))
    # every module of the simulator that binds its per-tick kernels (numba_setup.bind)
    saved = [(mod, mod.bind) for name, mod in list(sys.modules.items())
             if name.startswith("swarmlog.sim") and getattr(mod, "bind", None) is numba_setup.bind]
    try:
        for mod, _ in saved:
            mod.bind = bind
        drive_window(sim, ticks)
    finally:
        for mod, b in saved:
            mod.bind = b
    return clock.s / ticks / n * 1e6, baseline_us_per_rt(sim, max(20, min(ticks, 400)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="20,200,1000")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--floor", action="store_true", help="also time the tick's compiled calls")
    ap.add_argument("--kinds", action="store_true", help="also list the decisions by kind")
    args = ap.parse_args()
    warm()
    head = f"{'N':>6} {'ticks':>6} {'us/rt':>7} {'decide free':>12} {'controller':>11} {'decisions/tick':>15}"
    if args.floor:
        head += f" {'compiled':>9} {'pymunk':>7} {'glue':>6} {'x pymunk: run':>14} {'free':>5} {'compiled':>8}"
    print(head)
    for n in (int(s) for s in args.sizes.split(",")):
        ticks = WINDOWS.get(n, 300)
        kinds = {} if args.kinds else None
        results, end = capture(n, ticks, kinds)
        gc.collect()
        gc.freeze()  # the kept results: out of the collector's way in the timed runs
        for _ in range(args.rounds):
            plain, a = _timed(n, ticks, None)
            free, b = _timed(n, ticks, results)
            if not all(np.array_equal(x, y) for x, y in zip(a + b, end + end, strict=True)):
                raise SystemExit(f"N={n}: the free run is not the same run")
            row = (f"{n:>6} {ticks:>6} {plain:>7.2f} {free:>12.2f} {plain - free:>11.2f} "
                   f"{len(results) / ticks:>15.1f}")
            if args.floor:
                inside, base = _floor(n, ticks, results)
                row += (f" {inside:>9.2f} {base:>7.2f} {free - inside:>6.2f} {plain / base:>14.2f}"
                        f" {free / base:>5.2f} {inside / base:>8.2f}")
            print(row, flush=True)
        if kinds is not None:
            _print_kinds(kinds)
        gc.unfreeze()


if __name__ == "__main__":
    main()
