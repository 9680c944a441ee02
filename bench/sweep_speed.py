"""The whole thesis grid (540 runs) and its report, timed on this machine.

Usage: python bench/sweep_speed.py [-o runs/] [-j 2]

Prints the wall time of the sweep and of the report (#23's target: 540 runs + report <= 60 s on
2 cores; the first target was 10 minutes) and the report's invariants table over all runs. A
second call resumes (skips done runs). A run counter shows on a terminal only.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from swarmlog import aot


def main() -> None:
    os.environ.setdefault("SWARMLOG_NUMBA_BLAS", "off")  # as `swarmlog sweep` runs (its workers too)
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("-o", "--output", default="runs/thesis")
    ap.add_argument("-j", "--jobs", type=int, default=2)
    args = ap.parse_args()
    aot.ensure(say=print)  # the kernels as the CLI runs them (before anything imports them)
    from swarmlog.metrics.api import measure
    from swarmlog.metrics.report import invariants, report
    from swarmlog.sim.config import DATA_DIR
    from swarmlog.sweep import load_experiment, sweep
    out = Path(args.output)
    exp = load_experiment(DATA_DIR / "experiments" / "thesis.toml")
    t0 = time.perf_counter()
    tty = sys.stdout.isatty()  # a counter in place on a terminal; nothing in a log
    res = sweep(exp, out, jobs=args.jobs,
                progress=lambda k, n, row: tty and print(f"\r{k}/{n} runs", end="", flush=True))
    t_sweep = time.perf_counter() - t0
    print(f"{chr(10) if tty else ''}sweep: {res.total} runs ({res.skipped} already done, {res.done} run, {res.failed} failed) "
          f"in {t_sweep:.1f} s")
    t0 = time.perf_counter()
    path = report([out], out.parent / (out.name + "-report"), jobs=args.jobs)
    t_rep = time.perf_counter() - t0
    print(f"report: {t_rep:.1f} s -> {path}")
    print(f"total: {t_sweep + t_rep:.1f} s (#23's target: <= 60 s)")
    print(invariants(measure([out], jobs=args.jobs)))


if __name__ == "__main__":
    main()
