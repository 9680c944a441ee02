"""Hostile files, dead workers, full disks: bounded, recoverable, and said in one line."""

import contextlib
import errno
import hashlib
import os
import re
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from helpers import INTERRUPTIBLE, bomb

from swarmlog import SwarmlogError
from swarmlog.recorder.reader import open_recording
from swarmlog.session import record
from swarmlog.sim import load_config
from swarmlog.sweep import load_experiment, sweep

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-c", "import swarmlog; swarmlog.main()"]
GB = 1024**3


def peak_of(*args, cwd=None, timeout=120):
    """(return code, stdout, stderr, peak RSS in bytes) of one CLI process. The peak is the
    process's own high-water mark (VmHWM, read until it exits: a new address space from exec
    on, so not the forking test's), or GNU time's where it is installed."""
    gnu_time = Path("/usr/bin/time")
    if gnu_time.exists():
        r = subprocess.run([str(gnu_time), "-f", "%M", *CLI, *args], cwd=cwd, capture_output=True,
                           text=True, timeout=timeout)
        err, kb = r.stderr.rstrip("\n").rsplit("\n", 1) if "\n" in r.stderr.strip() else ("", r.stderr)
        code = r.returncode
        if code and err.startswith("Command exited with non-zero status"):
            err = ""
        err = "\n".join(x for x in err.splitlines() if not x.startswith("Command exited with"))
        return code, r.stdout, err, int(kb) * 1024
    p = subprocess.Popen([*CLI, *args], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    peak = 0
    while p.poll() is None:
        with contextlib.suppress(OSError, ValueError, StopIteration):
            status = Path(f"/proc/{p.pid}/status").read_text()
            peak = max(peak, int(next(x for x in status.splitlines() if x.startswith("VmHWM")).split()[1]))
        time.sleep(0.01)
    out, err = p.communicate(timeout=timeout)
    return p.returncode, out, err, peak * 1024


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    d = tmp_path_factory.mktemp("good")
    record(load_config(None, ["robots.count=8", "run.time_limit=60"], seed=1), d / "good.mcap")
    return d / "good.mcap"


# -- 1. decompression bombs ------------------------------------------------------------------
@pytest.mark.parametrize("size, kind", [(64 << 20, "user"), (64 << 20, "events"),
                                        (512 << 20, "user"), (5_800_000, "many_events")])
def test_a_decompression_bomb_is_refused_in_one_line_and_bounded(good, tmp_path, size, kind):
    p = bomb(good, tmp_path / "bomb.mcap", size, kind)
    assert p.stat().st_size < 500_000  # a small file that inflates a lot
    for args in (["info", str(p)], ["metrics", str(p), "-j", "1"],
                 ["replay", str(p), "-o", str(tmp_path / "b.rrd")]):
        code, out, err, peak = peak_of(*args, timeout=60)
        lines = err.strip().splitlines()
        assert code == 1 and len(lines) == 1 and "refused" in lines[0], (args, err)
        assert peak < 1 * GB, (args, peak)
    assert not (tmp_path / "b.rrd").exists()


# -- 6. a big file's lying message indexes ---------------------------------------------------
def _with_index(data: bytes, extra: bytes) -> bytes:
    """An extra top-level record before the data-end record (in the data section)."""
    import io

    from mcap.reader import make_reader
    s = make_reader(io.BytesIO(data)).get_summary()
    last = s.chunk_indexes[-1]
    at = last.chunk_start_offset + last.chunk_length + last.message_index_length
    return data[:at] + extra + data[at:]


@pytest.mark.parametrize("lie", ["a million extra entries", "an impossible length"])
def test_the_chunks_not_their_indexes_say_what_a_file_holds(good, tmp_path, lie):
    data = good.read_bytes()
    if lie == "a million extra entries":
        entries = np.zeros((1_000_000, 2), "<u8").tobytes()
        extra = struct.pack("<BQHI", 0x07, 6 + len(entries), 3, len(entries)) + entries
    else:
        extra = struct.pack("<BQHI", 0x07, 6 + 16, 3, 1 << 31) + b"\0" * 16
    p = tmp_path / "lie.mcap"
    p.write_bytes(_with_index(data, extra))
    small, big = open_recording(p), open_recording(p, lazy=True)
    truth = open_recording(good)
    assert small.ticks == big.ticks == truth.ticks
    assert big.complete == small.complete
    assert len(list(big.iter_batches())) > 1  # read a chunk at a time, every tick of it
    assert sum(len(b.ticks) for b in big.iter_batches()) == truth.ticks


# -- 2-4. sweeps: one owner, dead workers, a dead parent -------------------------------------
def _experiment(tmp_path: Path, seeds=(0, 1, 2, 3)) -> Path:
    p = tmp_path / "exp.toml"
    p.write_text(f"""
name = "rel"
scenario = "{ROOT / 'data/scenarios/thesis.toml'}"
seeds = {list(seeds)}
[axes]
"robots.count" = [14, 16]
[set]
"run.time_limit" = 400
""")
    return p


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """The experiment swept once, undisturbed: what every other sweep must match."""
    d = tmp_path_factory.mktemp("clean")
    res = sweep(load_experiment(_experiment(d)), d / "runs", jobs=2)
    assert res.done == 8 and res.failed == 0 and not res.retried
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in (d / "runs").glob("*.mcap")}


def _digests(folder: Path) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in folder.glob("*.mcap")}


def _start_sweep(exp: Path, out: Path, *more):
    return subprocess.Popen([*CLI, "sweep", str(exp), "-o", str(out), "-j", "2", *more],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, **INTERRUPTIBLE)


def _children(parent: int) -> list[int]:
    kids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            with contextlib.suppress(OSError, IndexError):
                stat = (d / "stat").read_text()
                if int(stat.rsplit(")", 1)[1].split()[1]) == parent:
                    kids.append(int(d.name))
    return kids


def _workers(parent: int) -> list[int]:
    """The pids of a sweep's worker processes (its children but multiprocessing's tracker)."""
    def cmdline(pid: int) -> str:
        with contextlib.suppress(OSError):
            return Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")
        return ""
    return [k for k in _children(parent) if "spawn_main" in cmdline(k)]


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _wait(cond, timeout=60.0):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if cond():
            return True
        time.sleep(0.05)
    return False


def test_a_second_sweep_into_the_same_folder_says_so_and_the_index_matches_the_files(tmp_path, clean):
    exp, out = _experiment(tmp_path), tmp_path / "runs"
    first = _start_sweep(exp, out)
    assert _wait(lambda: (out / ".sweep.lock").exists() and (out / ".sweep.lock").read_text())
    second = subprocess.run([*CLI, "sweep", str(exp), "-o", str(out)], capture_output=True, text=True)
    assert second.returncode == 1, second.stderr
    lines = second.stderr.strip().splitlines()
    assert len(lines) == 1 and "another sweep is writing into this folder" in lines[0]
    assert f"pid {first.pid}" in lines[0]
    _, err = first.communicate(timeout=300)
    assert first.returncode == 0, err
    idx = pl.read_parquet(out / "index.parquet")
    assert idx.height == 8 and not set(idx["outcome"]) - {"completed", "timeout"}
    assert _digests(out) == clean
    # an index that disagrees with its recordings is rebuilt from them
    idx.with_columns(outcome=pl.lit("error"), error=pl.lit("FileNotFoundError: x.mcap.part")) \
        .write_parquet(out / "index.parquet")
    again = subprocess.run([*CLI, "sweep", str(exp), "-o", str(out)], capture_output=True, text=True)
    assert again.returncode == 0 and "8 already done, 0 run now" in again.stdout
    assert not set(pl.read_parquet(out / "index.parquet")["outcome"]) - {"completed", "timeout"}


def test_a_killed_worker_costs_one_retry_not_the_sweep(tmp_path, clean):
    exp, out = _experiment(tmp_path), tmp_path / "runs"
    proc = _start_sweep(exp, out)
    assert _wait(lambda: len(list(out.glob("*.mcap.part"))) == 2 and len(_workers(proc.pid)) >= 2)
    for victim in _workers(proc.pid):  # both workers, mid-run: their runs are retried
        os.kill(victim, signal.SIGKILL)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    said = re.findall(r"run (\w+) \(seed \d.*\): its worker killed by SIGKILL; running it again", err)
    assert said and len(err.strip().splitlines()) == len(said), err
    idx = pl.read_parquet(out / "index.parquet")
    assert idx.height == 8 and not set(idx["outcome"]) - {"completed", "timeout"}
    assert _digests(out) == clean


def test_the_workers_end_with_their_parent_and_a_resume_completes(tmp_path, clean):
    exp, out = _experiment(tmp_path), tmp_path / "runs"
    proc = _start_sweep(exp, out)
    assert _wait(lambda: len(_workers(proc.pid)) >= 2 and list(out.glob("*.mcap.part")))
    workers = _children(proc.pid)  # the resource tracker too
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=60)
    assert _wait(lambda: not any(_alive(w) for w in workers), timeout=10), "orphan processes"
    left = _digests(out)  # nothing writes into the folder after the parent is gone
    time.sleep(1.5)
    assert _digests(out) == left
    again = subprocess.run([*CLI, "sweep", str(exp), "-o", str(out)], capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    idx = pl.read_parquet(out / "index.parquet")
    assert idx.height == 8 and not set(idx["outcome"]) - {"completed", "timeout"}
    assert not list(out.glob("*.part")) and _digests(out) == clean


# -- 5, 7. full disks, read-only folders, paths ------------------------------------------------
@contextlib.contextmanager
def tiny_disk(tmp_path: Path, size: str = "200k", read_only: bool = False):
    """A tmpfs of `size` (read-only if asked), where this machine lets the test mount one;
    None where it does not (the test injects the error instead)."""
    where = tmp_path / "disk"
    where.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                       capture_output=True)
    if r.returncode != 0:
        yield None
        return
    try:
        if read_only:
            (where / "sub").mkdir()
            subprocess.run(["mount", "-o", "remount,ro", str(where)], check=True)
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], capture_output=True)


def test_a_full_disk_is_one_line_and_leaves_a_readable_recording(tmp_path, monkeypatch):
    with tiny_disk(tmp_path) as disk:
        if disk is not None:
            out = disk / "run.mcap"
            r = subprocess.run([*CLI, "record", "-o", str(out)], capture_output=True, text=True)
            assert r.returncode == 1
            lines = r.stderr.strip().splitlines()
            assert len(lines) == 1 and str(out) in lines[0] and "disk full" in lines[0], r.stderr
            rec = open_recording(out)
            assert not rec.complete and "disk filled up" in rec.problem and rec.ticks > 0
            info = subprocess.run([*CLI, "info", str(out)], capture_output=True, text=True)
            assert info.returncode == 0 and "INCOMPLETE" in info.stdout
            rrd = disk / "x.rrd"  # the disk is still full
            r = subprocess.run([*CLI, "replay", str(out), "-o", str(rrd)], capture_output=True, text=True)
            assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1, r.stderr
            assert not rrd.exists() and not list(disk.glob("*.part"))
            return
    # no mount here: the same failure injected into the writer's file
    from swarmlog.recorder import writer as w
    real = w.McapWriter._finish_chunk
    calls = {"n": 0}

    def full(self):
        calls["n"] += 1
        if calls["n"] > 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self)
    monkeypatch.setattr(w.McapWriter, "_finish_chunk", full)
    out = tmp_path / "run.mcap"
    with pytest.raises(SwarmlogError, match="disk full"):
        record(load_config(None, []), out)
    assert "disk filled up" in open_recording(out).problem


def test_a_sweep_index_that_cannot_be_written_is_left_as_it_was(tmp_path, monkeypatch):
    exp = load_experiment(_experiment(tmp_path, seeds=(0,)))
    out = tmp_path / "runs"
    sweep(exp, out, jobs=1)
    before = (out / "index.parquet").read_bytes()

    def full(self, path, *a, **kw):
        Path(path).write_bytes(b"")
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(pl.DataFrame, "write_parquet", full)
    (out / "index.parquet").write_bytes(before)
    next(out.glob("*.mcap")).unlink()  # one run to redo: the index is written again
    with pytest.raises(SwarmlogError, match=r"index.parquet: disk full .* the index was not updated"):
        sweep(exp, out, jobs=1)
    assert (out / "index.parquet").read_bytes() == before
    assert not list(out.glob("*.tmp"))


@pytest.mark.parametrize("command", ["record", "sweep", "replay", "metrics", "report"])
def test_read_only_places_are_one_line_before_any_work(tmp_path, good, command):
    with tiny_disk(tmp_path, "1m", read_only=True) as disk:
        ro = disk if disk is not None else None
        if ro is None:  # no mount: a folder this user may not write (as root, nothing is)
            if os.geteuid() == 0:
                pytest.skip("needs a read-only mount or a user the permissions apply to")
            ro = tmp_path / "ro"
            ro.mkdir()
            ro.chmod(0o555)
        args = {"record": ["record", "-o", str(ro / "x.mcap")],
                "sweep": ["sweep", str(_experiment(tmp_path, seeds=(0,))), "-o", str(ro / "runs")],
                "replay": ["replay", str(good), "-o", str(ro / "x.rrd")],
                "metrics": ["metrics", str(good), "-o", str(ro / "m.csv")],
                "report": ["report", str(good.parent), "-o", str(ro / "rep")]}[command]
        r = subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=120)
        assert r.returncode == 1, r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and str(ro) in lines[0], r.stderr
        assert "read-only file system" in lines[0] or "permission denied" in lines[0]
        assert r.stdout == "" and "internal error" not in lines[0]


def test_a_file_where_a_folder_goes_and_the_reverse(tmp_path):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir").mkdir()
    for args, says in ((["sweep", "smoke", "-o", "afile"], "afile: exists and is not a folder"),
                       (["record", "-o", "adir", "--force"], "adir: is a directory"),
                       (["report", "adir", "-o", "afile"], "no recordings")):
        r = subprocess.run([*CLI, *args], cwd=tmp_path, capture_output=True, text=True)
        assert r.returncode == 1 and says in r.stderr and len(r.stderr.strip().splitlines()) == 1
