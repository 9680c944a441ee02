"""Parameter sweeps: an experiment file's grid x seeds, one MCAP per run, resumable.

Each (point, seed) is resolved to a config and written to `<config hash>.mcap` (the hash covers
every resolved value and the seed, so a run's name is stable across machines and reruns). A run
is written to `<hash>.mcap.part` and renamed only when it finished, so a folder never holds a
half-written `.mcap`: an interrupted sweep loses the runs in flight and, rerun, skips every
complete recording and redoes the rest. Runs go through a `concurrent.futures` executor: a local
process pool by default, or a Dask cluster's executor (`--dask ADDR`), the same code path.
"""

from __future__ import annotations

import itertools
import json
import multiprocessing
import signal
import time
import tomllib
import traceback
from collections.abc import Callable
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import polars as pl

from swarmlog import SwarmlogError
from swarmlog.sim.config import ConfigError, config_hash, find_file, load_config

INDEX = "index.parquet"


@dataclass(frozen=True)
class Job:
    key: str  # config hash, the file name
    overrides: tuple[str, ...]
    seed: int
    point: tuple[tuple[str, object], ...]  # axis values of this run
    scenario: str | None


@dataclass(frozen=True)
class Experiment:
    name: str
    scenario: str | None
    axes: dict[str, list]
    fixed: dict[str, object]
    seeds: list[int]

    def jobs(self) -> list[Job]:
        out = []
        keys = list(self.axes)
        fixed = [f"{k}={_toml_value(v)}" for k, v in self.fixed.items()]
        for values in itertools.product(*(self.axes[k] for k in keys)):
            point = tuple(zip(keys, values, strict=True))
            ov = tuple(fixed + [f"{k}={_toml_value(v)}" for k, v in point])
            for seed in self.seeds:
                cfg = load_config(self.scenario, list(ov), seed)
                out.append(Job(config_hash(cfg), ov, seed, point, self.scenario))
        return out


def _toml_value(v) -> str:
    """A value as a TOML override's right-hand side (tables and arrays inline: faults)."""
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, str):  # a literal string; a basic one when it holds a quote
        return f"'{v}'" if "'" not in v else json.dumps(v)
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)


def load_experiment(path: str | Path) -> Experiment:
    """An experiment file, by path or by the name of a bundled one (`swarmlog scenarios`)."""
    try:
        p = find_file(path, "experiments")
    except ConfigError as e:
        raise SwarmlogError(str(e)) from None
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise SwarmlogError(f"{p}: not valid TOML ({e})") from None
    unknown = set(data) - {"name", "scenario", "seeds", "axes", "set"}
    if unknown:
        raise SwarmlogError(f"{p}: unknown key {sorted(unknown)[0]!r} (expected name, scenario, seeds, axes, set)")
    scenario = data.get("scenario")
    if scenario is not None:  # relative to the experiment file, or a bundled scenario's name
        near = p.parent / scenario
        try:
            scenario = str(near.resolve() if near.is_file() else find_file(scenario, "scenarios"))
        except ConfigError as e:
            raise SwarmlogError(f"{p}: {e}") from None
    seeds = data.get("seeds", [0])
    if isinstance(seeds, dict):
        seeds = list(range(int(seeds.get("start", 0)), int(seeds.get("start", 0)) + int(seeds["count"])))
    if not isinstance(seeds, list) or not all(isinstance(s, int) and s >= 0 for s in seeds) or not seeds:
        raise SwarmlogError(f"{p}: seeds must be a list of integers >= 0, or {{start, count}}")
    axes = data.get("axes", {})
    for k, v in axes.items():
        if not isinstance(v, list) or not v:
            raise SwarmlogError(f"{p}: axes.{k} must be a non-empty list of values")
    exp = Experiment(data.get("name", p.stem), scenario, dict(axes), dict(data.get("set", {})), seeds)
    try:
        exp.jobs()[:1]
        load_config(scenario, [f"{k}={_toml_value(v[0])}" for k, v in axes.items()]
                    + [f"{k}={_toml_value(v)}" for k, v in exp.fixed.items()])
    except ConfigError as e:
        raise SwarmlogError(f"{p}: {e}") from None
    return exp


def _ignore_sigint() -> None:
    # workers: Ctrl-C reaches the whole process group; a recording in progress handles it
    # itself (ends as interrupted, discarded below), anything else must not break the pool
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_job(job: Job, out_dir: str) -> dict:
    """Record one run. Never raises: failures come back as rows with the error."""
    from swarmlog.session import record
    final = Path(out_dir) / f"{job.key}.mcap"
    part = final.with_suffix(".mcap.part")
    row = {"key": job.key, "path": str(final), "seed": job.seed, "outcome": "", "wall_s": 0.0,
           "sim_s": 0.0, "error": ""}
    row.update({f"cfg:{k}": str(v) for k, v in job.point})
    t0 = time.perf_counter()
    try:
        cfg = load_config(job.scenario, list(job.overrides), job.seed)
        res = record(cfg, part, force=True)
        row.update(outcome=res.outcome, sim_s=res.sim_seconds)
        if res.outcome == "interrupted":
            part.unlink(missing_ok=True)
        else:
            part.replace(final)
    except Exception as e:  # noqa: BLE001 - a failing run is recorded and the sweep goes on
        part.unlink(missing_ok=True)
        row.update(outcome="error", error=f"{type(e).__name__}: {e}",
                   traceback=traceback.format_exc(limit=5))
    row["wall_s"] = time.perf_counter() - t0
    return row


def _finished(path: Path):
    """The recording if it is a complete, finished run; None if it must be redone."""
    from swarmlog.recorder.reader import RecordingError, open_recording
    try:
        rec = open_recording(path)
    except RecordingError:
        return None
    return rec if rec.complete and rec.outcome != "interrupted" else None


@dataclass
class SweepResult:
    total: int
    skipped: int
    done: int
    failed: int
    interrupted: bool
    wall_s: float
    index: Path


def sweep(exp: Experiment, out_dir: str | Path, jobs: int = 2, dask: str | None = None,
          progress: Callable[[int, int, dict | None], None] | None = None,
          notice: Callable[[str], None] | None = None) -> SweepResult:
    """Run every (point, seed) of `exp` not yet recorded in `out_dir`. `progress(done, total,
    row)` after each run; `notice(text)` for what a user should hear of on the way."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for pattern in ("*.mcap.part", "*.starting"):  # runs in flight when a sweep was stopped
        for stale in out.glob(pattern):
            stale.unlink()
    all_jobs = exp.jobs()
    keys = [j.key for j in all_jobs]
    if len(set(keys)) != len(keys):
        raise SwarmlogError("two grid points resolve to the same config: check the axes")
    index_path = out / INDEX
    old = pl.read_parquet(index_path) if index_path.exists() else None
    rows: dict[str, dict] = {}
    if old is not None:
        for r in old.iter_rows(named=True):
            rows[r["key"]] = r
    todo = []
    for j in all_jobs:
        f = out / f"{j.key}.mcap"
        rec = _finished(f) if f.exists() else None
        if rec is not None:
            if j.key not in rows:  # the index was lost: rebuild the row from the file
                rows[j.key] = {"key": j.key, "path": str(f), "seed": j.seed, "outcome": rec.outcome,
                               "wall_s": None, "sim_s": rec.duration, "error": "",
                               **{f"cfg:{k}": str(v) for k, v in j.point}}
            continue
        if f.exists():
            f.unlink()  # incomplete or damaged: redo
        todo.append(j)
    skipped = len(all_jobs) - len(todo)
    t0 = time.perf_counter()
    done = failed = 0
    interrupted = False
    executor: Executor
    client = None
    if dask:
        try:
            from distributed import Client
        except ImportError:
            raise SwarmlogError("--dask needs the 'distributed' package: pip install 'swarmlog[cluster]'") from None
        try:
            client = Client(dask, timeout="10s")
        except OSError as e:
            raise SwarmlogError(f"--dask {dask}: cannot reach the scheduler ({e})") from None
        executor = client.get_executor()
    else:
        executor = ProcessPoolExecutor(max_workers=max(1, jobs), initializer=_ignore_sigint,
                                       mp_context=multiprocessing.get_context("spawn"))
    if progress:
        progress(skipped, len(all_jobs), None)
    last_write = time.monotonic()
    try:
        futures = [executor.submit(run_job, j, str(out)) for j in todo]
        for fut in as_completed(futures):
            row = fut.result()
            if row["outcome"] == "interrupted":
                continue
            rows[row["key"]] = row
            done += 1
            failed += row["outcome"] == "error"
            if progress:
                progress(skipped + done, len(all_jobs), row)
            if time.monotonic() - last_write > 5:
                _write_index(index_path, rows, keys)
                last_write = time.monotonic()
    except KeyboardInterrupt:
        interrupted = True
        for f in futures:
            f.cancel()
    finally:
        if client is not None:
            client.close()
        else:
            executor.shutdown(wait=True, cancel_futures=True)
        _write_index(index_path, rows, keys)
        for stale in out.glob("*.mcap.part"):
            stale.unlink()
    return SweepResult(len(all_jobs), skipped, done, failed, interrupted, time.perf_counter() - t0,
                       index_path)


def _write_index(path: Path, rows: dict[str, dict], order: list[str]) -> None:
    keep = [rows[k] for k in order if k in rows]
    if not keep:
        return
    df = pl.DataFrame(keep, infer_schema_length=None)
    tmp = path.with_suffix(".parquet.tmp")
    df.write_parquet(tmp)
    tmp.replace(path)
