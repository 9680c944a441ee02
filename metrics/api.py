"""Measuring many recordings: the documented Python API behind `swarmlog metrics`.

    from swarmlog.metrics import measure
    result = measure(["runs/"], jobs=2)
    result.robots   # polars: one row per robot and recording, config columns included
    result.runs     # polars: one row per recording
    result.errors   # [(path, message)] for files that could not be read
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, field
from pathlib import Path

import polars as pl

from swarmlog import SwarmlogError
from swarmlog.metrics.compute import compute
from swarmlog.recorder.reader import open_recording


def flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        elif isinstance(v, list):
            out[key] = str(v)
        else:
            out[key] = v
    return out


def expand_paths(items: Iterable[str | Path]) -> list[Path]:
    """Files as given; folders searched recursively for *.mcap, sorted."""
    out: list[Path] = []
    for it in items:
        p = Path(it)
        if p.is_dir():
            out.extend(sorted(p.rglob("*.mcap")))
        else:
            out.append(p)
    return out


def _one(path: Path):
    try:
        rec = open_recording(path)
        m = compute(rec)
    except SwarmlogError as e:
        return path, None, str(e)
    cfg = flatten(rec.config)
    cfg["seed"] = rec.seed
    grouping = {k: v for k, v in cfg.items() if k not in ("run.seed", "seed")}
    m.per_run["group_hash"] = hashlib.sha256(json.dumps(grouping, sort_keys=True, default=str)
                                             .encode()).hexdigest()[:12]
    m.per_run["config_hash"] = rec.config_record.get("config_hash", "")
    m.per_run["swarmlog_version"] = rec.config_record.get("swarmlog_version", "")
    return path, (m.per_robot, m.per_run, cfg, m.throughput), ""


@dataclass
class Measured:
    robots: pl.DataFrame
    runs: pl.DataFrame
    errors: list[tuple[str, str]] = field(default_factory=list)
    config_keys: list[str] = field(default_factory=list)
    throughput: pl.DataFrame | None = None  # path, time_s, role, cumulative: every deposit

    def where(self, held: dict[str, str]) -> Measured:
        """The runs (and their robots) whose config holds these values (`energy.level`: `emin`)."""
        robots, runs = self.robots, self.runs
        for k, v in held.items():
            robots = robots.filter(pl.col(f"cfg:{k}") == v)
            runs = runs.filter(pl.col(f"cfg:{k}") == v)
        return Measured(robots, runs, [], self.config_keys, None)

    def of_runs(self, mask: pl.Series) -> Measured:
        """The runs a boolean mask over `runs` keeps, and their robots."""
        runs = self.runs.filter(mask)
        return Measured(self.robots.filter(pl.col("path").is_in(runs["path"].to_list())), runs, [],
                        self.config_keys, None)


def pool(jobs: int, tasks: int):
    """`jobs` worker processes for measuring `tasks` recordings (and a report's figures), as a
    context; None in it when one process does (one job, or one recording). Spawned, not
    forked: polars' thread pool does not survive a fork (it deadlocks)."""
    if jobs <= 1 or tasks <= 1:
        return nullcontext(None)
    return ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"))


@contextmanager
def died_as_error():
    """A worker of the pool that died (killed, out of memory) as swarmlog's one-line error."""
    try:
        yield
    except BrokenProcessPool:
        raise SwarmlogError("a worker process died before the work was done (killed, or out of "
                            "memory?): run it again, or with -j 1 to work in one process") from None


def measure(items: Iterable[str | Path], jobs: int = 1,
            progress: Callable[[int, int], None] | None = None,
            executor: ProcessPoolExecutor | None = None) -> Measured:
    """The metrics of every recording in `items` (files, or folders searched for *.mcap), in
    `jobs` processes, or in the processes of `executor` when one is given (of `jobs`
    workers: the work is cut in chunks for that many)."""
    paths = expand_paths(items)
    if not paths:
        raise SwarmlogError("no recordings given (no .mcap files found)")
    results = []
    with nullcontext(executor) if executor is not None else pool(jobs, len(paths)) as ex, \
            died_as_error():
        done = (map(_one, paths) if ex is None else
                ex.map(_one, paths, chunksize=max(1, len(paths) // (jobs * 8))))
        for k, res in enumerate(done):
            results.append(res)
            if progress:
                progress(k + 1, len(paths))
    robots, rows, errors, keys, series = [], [], [], set(), []
    order: dict[str, None] = {}  # the robots' columns in order of first appearance
    for path, ok, err in results:
        if ok is None:
            errors.append((str(path), err))
            continue
        per_robot, per_run, cfg, throughput = ok
        series.append(throughput.select("time_s", "role", "cumulative")
                      .with_columns(path=pl.lit(str(path))))
        keys |= set(cfg)
        base = {"path": str(path), "seed": per_run["seed"], "outcome": per_run["outcome"],
                "complete": per_run["complete"]}
        robots.append(pl.concat([pl.DataFrame({k: [v] * per_robot.height for k, v in base.items()}),
                                 per_robot], how="horizontal"))
        rows.append({**per_run, **{f"cfg:{k}": str(v) for k, v in cfg.items()}})
        order.update(dict.fromkeys(robots[-1].columns))
        order.update(dict.fromkeys(f"cfg:{k}" for k in cfg))
    if not robots:
        raise SwarmlogError("no readable recording: " + "; ".join(e for _, e in errors))
    # one frame of the runs from their rows, and the robots' config columns joined from it by
    # path (a config frame a recording, for robots and runs, was most of the assembly's time)
    runs = pl.DataFrame(rows, infer_schema_length=None)
    cfg_cols = [c for c in runs.columns if c.startswith("cfg:")]
    robots = pl.concat(robots, how="diagonal_relaxed")
    by_path = runs.select("path", *cfg_cols).unique("path", keep="first", maintain_order=True)
    robots = robots.join(by_path, on="path", how="left", maintain_order="left").select(list(order))
    return Measured(robots, runs, errors, sorted(keys), pl.concat(series))
