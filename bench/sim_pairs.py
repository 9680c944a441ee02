"""Two code trees' simulation windows in alternating pairs, each tree in a warm process of its
own, taking turns one window at a time: on a machine whose speed swings within minutes, the two
halves of a pair run in the same phase, where back-to-back runs of bench/sim_speed.py did not.

Usage: python bench/sim_pairs.py --a OTHER_PYTHON [--b PYTHON] [--sizes 20,200,1000,2000]
       [--rounds 10] [--free-b]

OTHER_PYTHON is the interpreter of a venv with the other tree installed (e.g. a git worktree at
an older commit, `pip install -e` into its own venv); --b defaults to this interpreter. Each
process runs this file with --worker and steps bench/sim_speed.py's windows (the thesis world's
whole run at N = 20; the scaled world's first 1,000 / 300 / 200 ticks at N = 200 / 1,000 /
2,000) with this tree's sim_speed.py and whatever swarmlog its interpreter imports, after
sim_speed's warm-up (every compiled kernel loaded). A tree older than the run loop's stop
(the code #23 was filed on) is stepped by its own `step` (sim_speed.drive_window). The order
within a pair alternates. Printed per size: each tree's median microseconds per robot-tick,
the median over pairs of b / a per robot-tick with its range (below 1: b is faster), and how
each tree's last run ended (the thesis run must have `completed` for its figure to count; a
window says `(window)`). Per robot-tick, because a whole run's ticks differ between trees
whose rules differ.

With --free-b, tree b's controller costs nothing (b must have the controller seam, sim/core/):
before each timed window b runs the same window once untimed, keeping every decision's
result, and the timed run hands those back in order instead of deciding (bench/
controller_share.py's `capture` and `give`, its free run: decide is a pure function and the
run deterministic, so it is the same run; the robots' end positions and states are checked,
and the outcomes printed). b / a is then what b's engine, its compiled passes, pymunk and the
seam's per-decision observation and effects cost against the whole of a's tick: the share of
a target that the engine leaves a controller.
"""

from __future__ import annotations

import argparse
import gc
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def _worker(free: bool) -> None:
    """One tree's side: sim_speed's windows, one a request ('n ticks' in, 'us/rt ticks
    outcome' out), after sim_speed's warm-up; with `free`, its decisions made free."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import sim_speed
    if free:
        import controller_share

    sim_speed.warm()
    print("ready", flush=True)
    for line in sys.stdin:
        n, ticks = map(int, line.split())
        sim = sim_speed.window_sim(n)
        if free:  # (the kept results out of the collector's way while timed)
            results, end = controller_share.capture(n, ticks)
            gc.collect()
            gc.freeze()
            controller_share.give(sim, results)
        t0 = time.perf_counter()
        done = sim_speed.drive_window(sim, ticks)
        if free:
            gc.unfreeze()
            if not all(np.array_equal(x, y) for x, y in
                       zip((sim.physics.read()[0], sim.robots.state), end, strict=True)):
                raise SystemExit(f"N={n}: the run with its decisions given is not the same run")
        outcome = sim.outcome or "(window)"
        print(f"{(time.perf_counter() - t0) / done / n * 1e6} {done} {outcome}", flush=True)


class _Tree:
    def __init__(self, python: str, free: bool = False):
        self.python, self.outcome = python, ""
        self.p = subprocess.Popen([python, str(Path(__file__).resolve()), "--worker"]
                                  + (["--free"] if free else []),
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        if self.p.stdout.readline().strip() != "ready":
            raise SystemExit(f"{python}: the worker did not start (is swarmlog installed there?)")

    def window(self, n: int, ticks: int) -> float:
        """Microseconds per robot-tick of one window (its outcome kept as `outcome`)."""
        self.p.stdin.write(f"{n} {ticks}\n")
        self.p.stdin.flush()
        line = self.p.stdout.readline().split()
        if not line:
            raise SystemExit(f"{self.python}: the worker stopped (its error is above)")
        self.outcome = line[2]
        return float(line[0])

    def close(self) -> None:
        self.p.stdin.close()
        self.p.wait()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--a", help="the other tree's interpreter (required)")
    ap.add_argument("--b", default=sys.executable, help="this tree's (default: this interpreter)")
    ap.add_argument("--sizes", default="20,200,1000,2000")
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--free-b", action="store_true",
                    help="tree b's decisions made free (the engine's share of the tick)")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--free", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        return _worker(args.free)
    if not args.a:
        ap.error("--a (the other tree's interpreter) is required")
    a, b = _Tree(args.a), _Tree(args.b, free=args.free_b)
    print(f"{'N':>6} {'a us/rt':>8} {'b us/rt':>8} {'b/a':>6}  {'range':>11}  outcome a / b "
          f"({args.rounds} pairs{'; b: decisions free' if args.free_b else ''})")
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from sim_speed import WINDOWS
    for n in (int(s) for s in args.sizes.split(",")):
        ticks = WINDOWS.get(n) or 10**9
        a.window(n, ticks), b.window(n, ticks)  # one window each before the pairs
        ra, rb = [], []
        for r in range(args.rounds):
            for tree, out in ((a, ra), (b, rb)) if r % 2 == 0 else ((b, rb), (a, ra)):
                out.append(tree.window(n, ticks))
        pairs = [y / x for x, y in zip(ra, rb, strict=True)]
        print(f"{n:>6} {statistics.median(ra):>8.2f} {statistics.median(rb):>8.2f} "
              f"{statistics.median(pairs):>6.3f}  {min(pairs):.3f}-{max(pairs):.3f}  "
              f"{a.outcome} / {b.outcome}", flush=True)
    a.close()
    b.close()


if __name__ == "__main__":
    main()
