"""Parameter sweeps: an experiment file's grid x seeds, one MCAP per run, resumable.

Each (point, seed) is resolved to a config and written to `<config hash>.mcap` (the hash covers
every resolved value and the seed, so a run's name is stable across machines and reruns). A run
is written to `<hash>.mcap.part` and renamed only when it finished, so a folder never holds a
half-written `.mcap`: an interrupted sweep loses the runs in flight and, rerun, skips every
complete recording and redoes the rest; the index is rebuilt from the recordings wherever it
disagrees with them. One sweep owns a folder at a time (a lock the kernel drops when its
holder dies). Runs go to local worker processes (swarmlog/workers.py: a run whose worker died
runs again in a fresh one; workers end with their parent) or to a Dask cluster's executor
(`--dask ADDR`).
"""

from __future__ import annotations

import errno
import fcntl
import functools
import itertools
import json
import os
import signal
import threading
import time
import tomllib
import traceback
from collections.abc import Callable, Iterator
from concurrent.futures import as_completed
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import polars as pl

from swarmlog import DISK_ERRNOS, SwarmlogError, cannot_write, describe_os_error, os_cause
from swarmlog.interrupts import INTERRUPTED
from swarmlog.sim.config import ConfigError, config_hash, find_file, load_config
from swarmlog.sim.config.files import parse_toml
from swarmlog.sim.core.controller import load_controller
from swarmlog.workers import Died, WorkerPool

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
        """The grid's runs in order, each resolved (its config hash names its file). Resolved
        once: `load_experiment` checks every run resolves, and the sweep goes on with them."""
        return list(self._jobs)

    @functools.cached_property
    def _jobs(self) -> tuple[Job, ...]:
        out = []
        keys = list(self.axes)
        fixed = [f"{k}={_toml_value(v)}" for k, v in self.fixed.items()]
        for values in itertools.product(*(self.axes[k] for k in keys)):
            point = tuple(zip(keys, values, strict=True))
            ov = tuple(fixed + [f"{k}={_toml_value(v)}" for k, v in point])
            for seed in self.seeds:
                cfg = load_config(self.scenario, list(ov), seed)
                out.append(Job(config_hash(cfg), ov, seed, point, self.scenario))
        return tuple(out)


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
        data = parse_toml(p.read_text(encoding="utf-8"))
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
        exp.jobs()  # every run resolves (kept: the sweep goes on with them)
        first = load_config(scenario, [f"{k}={_toml_value(v[0])}" for k, v in axes.items()]
                            + [f"{k}={_toml_value(v)}" for k, v in exp.fixed.items()])
        for name in {first.controller, *map(str, axes.get("controller", []))}:
            load_controller(name)  # every controller the grid names loads: a typo fails here
    except SwarmlogError as e:
        raise SwarmlogError(f"{p}: {e}") from None
    return exp


def _ignore_sigint() -> None:
    # workers: Ctrl-C reaches the whole process group; a recording in progress handles it
    # itself (ends as interrupted, discarded below), anything else must not break the pool
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _job_row(job: Job, final: Path) -> dict:
    return {"key": job.key, "path": str(final), "seed": job.seed, "outcome": "", "wall_s": 0.0,
            "sim_s": 0.0, "error": "", **{f"cfg:{k}": str(v) for k, v in job.point}}


def run_job(job: Job, out_dir: str) -> dict:
    """Record one run. Never raises: failures come back as rows with the error (a full disk
    marked `fatal`: no later run can succeed)."""
    from swarmlog.session import record
    final = Path(out_dir) / f"{job.key}.mcap"
    part = final.with_suffix(".mcap.part")
    row = _job_row(job, final)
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
        cause = e.__cause__ if isinstance(e.__cause__, OSError) else e
        if isinstance(cause, OSError) and cause.errno in DISK_ERRNOS:
            row["fatal"] = describe_os_error(cause, final)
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
    retried: list[str] = field(default_factory=list)  # runs whose worker died, run again
    rebuilt: int = 0  # index rows taken from the recordings themselves


LOCK = ".sweep.lock"


@contextmanager
def owning(out: Path):
    """Hold the folder for this sweep: one sweep writes into a folder at a time. The lock is
    the kernel's (flock), so a sweep that dies, however it dies, holds it no more."""
    path = out / LOCK
    f = open(path, "a+")  # noqa: SIM115
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.seek(0)
        who = f.read().strip() or "another process"
        f.close()
        raise SwarmlogError(f"{out}: another sweep is writing into this folder ({who}); wait "
                            "for it to end, or give another -o") from None
    f.seek(0)
    f.truncate()
    f.write(f"pid {os.getpid()}, since {time.strftime('%Y-%m-%d %H:%M:%S')}\n")
    f.flush()
    try:
        yield
    finally:
        f.close()  # the lock goes with the file


def _reconcile(out: Path, all_jobs: list[Job], rows: dict[str, dict]) -> tuple[list[Job], int]:
    """The jobs still to run, and the index rows rebuilt from the recordings: a finished
    recording is the truth about its run (an index row that disagrees with it, or none, is
    replaced by what the file says; the wall time only an old row can tell); a recording that
    is not finished is redone."""
    todo, rebuilt = [], 0
    for j in all_jobs:
        f = out / f"{j.key}.mcap"
        rec = _finished(f) if f.exists() else None
        if rec is not None:
            old = rows.get(j.key)
            if old is None or old.get("outcome") != rec.outcome or old.get("error"):
                row = _job_row(j, f)
                row.update(outcome=rec.outcome, sim_s=rec.duration,
                           wall_s=old.get("wall_s") if old and not old.get("error") else None)
                rows[j.key] = row
                rebuilt += 1
            continue
        if f.exists():
            f.unlink()  # incomplete or damaged: redo
        rows.pop(j.key, None)
        todo.append(j)
    return todo, rebuilt


def _prepare(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise SwarmlogError(f"{out}: exists and is not a folder (-o names the sweep's folder)")
    why = cannot_write(out)
    if why:
        raise SwarmlogError(f"{out}: cannot write the sweep there ({why})")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise SwarmlogError(f"{out}: cannot write into it ({os_cause(e)})") from None


def sweep(exp: Experiment, out_dir: str | Path, jobs: int = 2, dask: str | None = None,
          progress: Callable[[int, int, dict | None], None] | None = None,
          notice: Callable[[str], None] | None = None) -> SweepResult:
    """Run every (point, seed) of `exp` not yet recorded in `out_dir`. `progress(done, total,
    row)` after each run; `notice(text)` for what a user should hear of on the way (a run
    retried after its worker died)."""
    out = Path(out_dir)
    _prepare(out)
    all_jobs = exp.jobs()
    keys = [j.key for j in all_jobs]
    if len(set(keys)) != len(keys):
        raise SwarmlogError("two grid points resolve to the same config: check the axes")
    with owning(out):
        for pattern in ("*.mcap.part", "*.starting"):  # runs in flight when a sweep was stopped
            for stale in out.glob(pattern):
                stale.unlink()
        index_path = out / INDEX
        rows: dict[str, dict] = {}
        if index_path.exists():
            try:
                rows = {r["key"]: r for r in pl.read_parquet(index_path).iter_rows(named=True)}
            except Exception:  # noqa: BLE001 - a damaged index is rebuilt from the recordings
                rows = {}
        todo, rebuilt = _reconcile(out, all_jobs, rows)
        res = SweepResult(len(all_jobs), len(all_jobs) - len(todo), 0, 0, False, 0.0, index_path,
                          rebuilt=rebuilt)
        t0 = time.perf_counter()
        if rebuilt:
            _write_index(index_path, rows, keys)
        if progress:
            progress(res.skipped, res.total, None)
        tell = notice or (lambda _text: None)
        try:
            runs = _dask(dask, todo, out) if dask else _local(jobs, todo, out, res, tell)
            last_write = time.monotonic()
            for row in runs:
                if row["outcome"] == "interrupted":
                    continue
                rows[row["key"]] = {k: v for k, v in row.items() if k != "fatal"}
                res.done += 1
                res.failed += row["outcome"] == "error"
                if progress:
                    progress(res.skipped + res.done, res.total, row)
                if row.get("fatal"):
                    raise SwarmlogError(f"{row['fatal']}: the sweep stopped (its finished runs "
                                        "are kept; rerun it once there is room)")
                if time.monotonic() - last_write > 5:
                    _write_index(index_path, rows, keys)
                    last_write = time.monotonic()
        except KeyboardInterrupt:
            res.interrupted = True
        finally:
            res.interrupted |= INTERRUPTED.is_set()
            _write_index(index_path, rows, keys)
            for stale in out.glob("*.mcap.part"):
                stale.unlink()
        res.wall_s = time.perf_counter() - t0
    return res


def _local(jobs: int, todo: list[Job], out: Path, res: SweepResult, tell) -> Iterator[dict]:
    """The runs on local worker processes (swarmlog/workers.py): a run whose worker died is
    run once more in a fresh one; a run that loses its worker twice is recorded as an error."""
    if not todo:
        return
    pool = WorkerPool(min(max(1, jobs), len(todo)), functools.partial(_run_in_worker, str(out)),
                      setup=_ignore_sigint)
    tries: dict[str, int] = {}
    ctrl_c = threading.Event()

    def stopped() -> bool:  # Ctrl-C here, or one the command got that a library swallowed
        return ctrl_c.is_set() or INTERRUPTED.is_set()
    try:
        queue = list(todo)
        while queue:
            again = []
            for job, got in pool.run(queue, stop=stopped):
                if not isinstance(got, Died):
                    yield got
                    continue
                (out / f"{job.key}.mcap.part").unlink(missing_ok=True)
                tries[job.key] = tries.get(job.key, 0) + 1
                what = f"run {job.key} (seed {job.seed}{''.join(f', {k}={v}' for k, v in job.point)})"
                if tries[job.key] == 1:
                    tell(f"{what}: its worker {got.how}; running it again in a fresh worker")
                    res.retried.append(job.key)
                    again.append(job)
                else:
                    row = _job_row(job, out / f"{job.key}.mcap")
                    row.update(outcome="error", error=f"its worker {got.how}, twice")
                    yield row
            queue = [] if stopped() else again
        if stopped():
            raise KeyboardInterrupt
    except KeyboardInterrupt:
        ctrl_c.set()
        pool.signal_busy(signal.SIGINT)  # a Ctrl-C for the parent alone reaches the runs too
        # the runs in flight end as interrupted, within seconds; the pool's close ends the rest
        for _job, got in pool.run([], stop=stopped, timeout=INTERRUPT_GRACE_S):
            if not isinstance(got, Died):
                yield got
        raise
    finally:
        pool.close()


INTERRUPT_GRACE_S = 15.0  # how long Ctrl-C waits for the runs in flight to end as interrupted


def _run_in_worker(out_dir: str, job: Job) -> dict:
    return run_job(job, out_dir)


def _dask(address: str, todo: list[Job], out: Path) -> Iterator[dict]:
    """The runs on a Dask cluster, through its concurrent.futures executor."""
    try:
        from distributed import Client
    except ImportError:
        raise SwarmlogError("--dask needs the 'distributed' package: pip install 'swarmlog[cluster]'") from None
    try:
        client = Client(address, timeout="10s")
    except OSError as e:
        raise SwarmlogError(f"--dask {address}: cannot reach the scheduler ({e})") from None
    try:
        executor = client.get_executor()
        futures = [executor.submit(run_job, j, str(out)) for j in todo]
        try:
            for fut in as_completed(futures):
                yield fut.result()
        except BaseException:
            for f in futures:
                f.cancel()
            raise
    finally:
        client.close()


def _write_index(path: Path, rows: dict[str, dict], order: list[str]) -> None:
    """The index, replaced whole or not at all: written beside it and renamed (a full disk
    leaves the old one as it was)."""
    keep = [rows[k] for k in order if k in rows]
    if not keep:
        return
    df = pl.DataFrame(keep, infer_schema_length=None)
    tmp = path.with_suffix(".parquet.tmp")
    try:
        df.write_parquet(tmp)
        tmp.replace(path)
    except (OSError, pl.exceptions.ComputeError) as e:
        tmp.unlink(missing_ok=True)
        cause = e if isinstance(e, OSError) else OSError(errno.ENOSPC, str(e))
        if not isinstance(e, OSError) and "No space" not in str(e):
            cause = OSError(errno.EIO, str(e).splitlines()[0])
        raise SwarmlogError(f"{describe_os_error(cause, path)}: the index was not updated (the "
                            "recordings are kept; the next run of the sweep rebuilds it)") from None
