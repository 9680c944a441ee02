"""The kernels compiled ahead of time (swarmlog/aot.py): their declared types, the build, the
same bytes as numba's JIT, no numba in the process, and what happens when a build cannot be
made or a module is damaged. The suite itself runs with SWARMLOG_AOT=off (conftest.py); the
module is built here, once, into a cache of this test's own."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import run_sha

from swarmlog import aot, numba_setup
from swarmlog.session import record
from swarmlog.sim.config import load_config

# ---------------------------------------------------------------- declared types


def test_signatures_read_as_declared():
    args, ret = aot.parse("(f8[:, ::1], i8[:], b1, bytes, (u1[::1], f4[:, :, ::1])) -> (i8, f8)")
    assert args == (("array", "f8", 2, True), ("array", "i8", 1, False), ("scalar", "b1"),
                    ("bytes",), ("tuple", (("array", "u1", 1, True), ("array", "f4", 3, True))))
    assert ret == ("tuple", (("scalar", "i8"), ("scalar", "f8")))
    assert aot.parse("() -> none") == ((), ("none",))
    for bad in ("(f8)", "f8 -> none", "(q8) -> none", "(f8[::1, :]) -> none", "(u1) -> none",
                "((f8) -> none"):
        with pytest.raises(ValueError):
            aot.parse(bad)


def test_a_call_fits_a_version_only_with_its_exact_types():
    check = aot.checker(aot.parse("(f8[:, ::1], i8[:], f8, i8, b1, bytes, (b1[::1],)) -> none")[0])
    good = [np.zeros((3, 2)), np.zeros(4, np.int64)[::2], 1.5, 3, True, b"x",
            (np.zeros(2, bool),)]
    assert check(good)
    assert check([*good[:2], np.float64(1.5), np.int64(3), np.bool_(True), *good[5:]])
    wrong = {0: np.zeros((3, 2), np.float32), 1: np.zeros((4, 1), np.int64), 2: 1, 3: 1.0,
             4: 1, 5: bytearray(b"x"), 6: (np.zeros(2, np.int64),)}
    for i, value in wrong.items():
        assert not check([*good[:i], value, *good[i + 1:]]), i
    assert not check([np.zeros((2, 3)).T, *good[1:]])  # not C-contiguous where declared
    assert not check(good[:-1])


def test_every_declared_kernel_is_typed_for_the_build():
    import importlib
    import pkgutil

    import swarmlog.recorder
    import swarmlog.sim
    for pkg in (swarmlog.sim, swarmlog.recorder):  # every module of the two (mapped in apart)
        for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
            importlib.import_module(m.name)
    # every module that defines kernels is one the build imports and the key hashes, and every
    # other module of sim/kernels/ (constants the kernels compile in: lanes.py's rows) is hashed
    assert {k.module for k in numba_setup.REGISTRY} <= set(aot.KERNEL_MODULES)
    import swarmlog.sim.kernels as kernels
    for m in pkgutil.iter_modules(kernels.__path__, kernels.__name__ + "."):
        assert m.name in aot.KERNEL_MODULES or m.name in aot._ALSO_HASHED, m.name
    declared = [k for k in numba_setup.REGISTRY if k.aot]
    names = {k.name for k in declared}
    # the kernels the engine, the radio, the cells, the recorder and the reader call
    assert {"steer", "wake_scan", "progress", "poses", "odometry", "tally", "follow_targets",
            "radio_rows", "persist_step", "nearest_free_block",
            "home_slot", "nearest_point", "_put_tick", "_put_extra", "_decode_rows",
            "split_chunk", "group_messages", "gather"} <= names
    for k in declared:
        for sig in k.aot:
            args, ret = aot.parse(sig)
            assert aot.numba_type(ret) is not None
            assert len(args) == k.fn.__code__.co_argcount, k.name


# ---------------------------------------------------------------- built, and used

SCALED = ["robots.count=200"]
ENERGY = ["chargers.count=2", 'chargers.mode="dynamic"', "task.multi_collect=true"]
PROBE = rf"""
import hashlib, json, sys
from swarmlog import aot
built = aot.ensure(say=lambda line: print(line, file=sys.stderr))
from swarmlog.session import record
from swarmlog.sim.config import load_config
from swarmlog.metrics import measure
sys.path.insert(0, "tests")
from helpers import run_sha
res = record(load_config(None, [], 0), sys.argv[1], force=True)
out = {{"built": built, "outcome": res.outcome,
       "sha": hashlib.sha256(open(sys.argv[1], "rb").read()).hexdigest(),
       "measured": measure([sys.argv[1]]).runs.height,
       "scaled": run_sha({SCALED!r}, 0, path="scaled", max_ticks=150),
       "energy": run_sha({ENERGY!r}, 0, max_ticks=600),
       "numba": "numba" in sys.modules}}
print("RESULT " + json.dumps(out))
"""


def _start(tmp: Path, cache: Path, name: str) -> subprocess.Popen:
    """PROBE in a process of its own, through the module in `cache` (built if need be)."""
    env = {**os.environ, aot.CACHE_ENV: str(cache), aot.ENV: "on"}
    return subprocess.Popen([sys.executable, "-c", PROBE, str(tmp / f"{name}.mcap")], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=Path(__file__).parent.parent)


def _result(p: subprocess.Popen) -> tuple[dict, str]:
    out, err = p.communicate(timeout=900)
    assert p.returncode == 0, err[-3000:]
    line = next(x for x in out.splitlines() if x.startswith("RESULT "))
    return json.loads(line[len("RESULT "):]), err


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """Two processes ask for the module at once, in an empty cache: one builds it, the other
    waits for that build; each then records and measures through it."""
    tmp = tmp_path_factory.mktemp("aot")
    cache = tmp / "cache"
    done = [_result(p) for p in [_start(tmp, cache, f"p{i}") for i in range(2)]]
    return tmp, cache, [r for r, _ in done], [e for _, e in done]


def test_one_build_serves_processes_that_ask_at_once(built):
    _, cache, results, errs = built
    assert [r["built"] for r in results] == [True, True]
    assert sum("compiling swarmlog's kernels" in e for e in errs) == 1  # the other one waited
    homes = [p.name for p in cache.iterdir() if p.name.startswith("kernels-")]
    assert homes == [f"kernels-{aot.key()}"]  # no build folder left behind, nothing failed


def test_compiled_kernels_record_the_same_bytes_as_numba_and_numba_is_never_imported(built, tmp_path):
    _, _, results, _ = built
    res = record(load_config(None, [], 0), tmp_path / "jit.mcap", force=True)  # numba's JIT here
    jit_sha = hashlib.sha256((tmp_path / "jit.mcap").read_bytes()).hexdigest()
    scaled = run_sha(SCALED, 0, path="scaled", max_ticks=150)
    energy = run_sha(ENERGY, 0, max_ticks=600)
    for r in results:
        assert r["outcome"] == res.outcome == "completed"
        assert (r["sha"], r["scaled"], r["energy"]) == (jit_sha, scaled, energy)
        assert r["measured"] == 1
        assert r["numba"] is False  # recording, a tiled world, energy robots and the metrics


def test_a_damaged_module_is_built_again_and_stale_versions_go(built, tmp_path):
    _, cache, _, _ = built
    import shutil
    mine = tmp_path / "cache"
    shutil.copytree(cache, mine)
    old, recent = mine / "kernels-0123456789abcdef0123", mine / "kernels-fedcba98765432109876"
    for p in (old, recent):
        p.mkdir()
        (p / "seal.json").write_text("{}")
    month = 31 * 86400
    os.utime(old, (old.stat().st_atime - month, old.stat().st_mtime - month))
    lib = next((mine / f"kernels-{aot.key()}").glob(aot.MODULE + ".*"))
    lib.write_bytes(lib.read_bytes()[:4096])  # cut short, as by a full disk
    result, err = _result(_start(tmp_path, mine, "again"))
    assert result["built"] and not result["numba"] and "compiling" in err
    assert result["sha"] == built[2][0]["sha"]
    assert not old.exists() and recent.exists()  # another version's module, untouched 31 days


def test_a_call_of_other_types_goes_to_numba_with_the_same_answer(built):
    _, cache, _, _ = built
    code = (
        "import numpy as np, sys\n"
        "from swarmlog.sim.kernels import ledger, grid\n"
        "from swarmlog import numba_setup\n"
        "assert isinstance(ledger.poses, numba_setup.Compiled), type(ledger.poses)\n"
        "pos = np.arange(6, dtype=np.float64).reshape(3, 2); th = np.array([0.5, 1.5, -2.0])\n"
        "outs = []\n"
        "for p in (pos, pos.astype(np.float32)):\n"
        "    p64, t64, lg = np.empty((3, 2)), np.empty(3), np.empty((3, 3), np.float32)\n"
        "    ledger.poses(p, th, p64, t64, lg); outs.append(lg.tolist())\n"
        "    print('NUMBA', 'numba' in sys.modules)\n"
        "print('SAME', outs[0] == outs[1])\n"
        "print('SIDE', grid.grid_side(100, 15.0, 2.0, 2.0))\n")  # a kernel only other kernels call
    env = {**os.environ, aot.CACHE_ENV: str(cache), aot.ENV: "on"}
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.splitlines()[:3] == ["NUMBA False", "NUMBA True", "SAME True"], r.stdout
    assert "SIDE 7" in r.stdout


# ---------------------------------------------------------------- builds that fail


def _fake_python(tmp_path: Path, body: str) -> str:
    exe = tmp_path / "python"
    exe.write_text(f"#!/bin/sh\n{body}\n")
    exe.chmod(0o755)
    return str(exe)


def _fresh(monkeypatch, cache: Path) -> None:
    monkeypatch.setenv(aot.CACHE_ENV, str(cache))
    monkeypatch.setenv(aot.ENV, "on")
    monkeypatch.setattr(aot, "_loaded", {})


def test_a_build_that_fails_says_so_once_and_is_not_tried_again(tmp_path, monkeypatch):
    _fresh(monkeypatch, tmp_path / "cache")
    monkeypatch.setattr(aot.sys, "executable",
                        _fake_python(tmp_path, "echo 'error: no C compiler' >&2; exit 1"))
    said: list[str] = []
    assert aot.ensure(say=said.append) is False
    assert said[-1].startswith("note: could not compile the kernels ahead of time (error: no C compiler)")
    assert said[-1].endswith(f"kernels-{aot.key()}.failed to try again)")
    said.clear()
    assert aot.ensure(say=said.append) is False and said == []  # noted: not built again
    assert (tmp_path / "cache" / f"kernels-{aot.key()}.failed").read_text().startswith("error")
    assert sorted(p.name for p in (tmp_path / "cache").iterdir()) == [
        ".lock", f"kernels-{aot.key()}.failed"]  # the build's own folder is gone


def test_a_build_that_leaves_no_module_is_noted_too(tmp_path, monkeypatch):
    _fresh(monkeypatch, tmp_path / "cache")
    monkeypatch.setattr(aot.sys, "executable", _fake_python(tmp_path, "exit 0"))
    said: list[str] = []
    assert aot.ensure(say=said.append) is False
    assert "(exit status 0)" in said[-1]
    assert (tmp_path / "cache" / f"kernels-{aot.key()}.failed").exists()  # not built every time


@pytest.mark.parametrize("end", ["kill -TERM $$",  # interrupted
                                 "echo 'OSError: [Errno 28] No space left on device' >&2; exit 75"])
def test_an_interrupted_or_disk_full_build_is_tried_again_next_time(tmp_path, monkeypatch, end):
    _fresh(monkeypatch, tmp_path / "cache")
    monkeypatch.setattr(aot.sys, "executable", _fake_python(tmp_path, end))
    said: list[str] = []
    assert aot.ensure(say=said.append) is False
    assert not (tmp_path / "cache" / f"kernels-{aot.key()}.failed").exists()
    assert "to try again" not in said[-1]
    assert aot.ensure(say=said.append) is False
    assert sum("compiling" in s for s in said) == 2  # tried again


def test_an_unusable_cache_is_one_note_and_numba_compiles(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    _fresh(monkeypatch, blocker / "cache")
    said: list[str] = []
    assert aot.ensure(say=said.append) is False
    assert len(said) == 1 and said[0].startswith("note: cannot use the kernel cache")


def test_a_missing_kernel_source_is_named_and_numba_compiles(tmp_path, monkeypatch):
    # the key hashes the kernels' source: an install without one of its files says which,
    # not that the cache is unusable, and builds nothing
    _fresh(monkeypatch, tmp_path / "cache")
    missing = tmp_path / "motion.py"
    monkeypatch.setattr(aot, "_source_files", lambda: [missing])
    aot.key.cache_clear()
    try:
        said: list[str] = []
        assert aot.ensure(say=said.append) is False
        assert said == [f"note: cannot read the kernels' source ({missing}: no such file or "
                        "directory); numba compiles the kernels instead"]
        assert not (tmp_path / "cache").exists()
    finally:
        aot.key.cache_clear()


def test_off_means_nothing_is_built_or_loaded(tmp_path, monkeypatch):
    _fresh(monkeypatch, tmp_path / "cache")
    monkeypatch.setenv(aot.ENV, "off")
    assert aot.ensure() is False and aot.loaded() is None
    assert not (tmp_path / "cache").exists()


def test_the_build_tells_a_full_disk_from_a_failure(monkeypatch, capsys):
    import errno

    from swarmlog import aot_build

    def full(out):
        raise OSError(errno.ENOSPC, "No space left on device")

    def broken(out):
        raise RuntimeError("linker failed")
    monkeypatch.setattr(aot_build, "build", full)
    assert aot_build.main("x") == aot.TRANSIENT
    monkeypatch.setattr(aot_build, "build", broken)
    assert aot_build.main("x") == 1
    assert capsys.readouterr().err.splitlines() == [
        "OSError: [Errno 28] No space left on device", "RuntimeError: linker failed"]


def test_ctrl_c_during_the_build_stops_the_command_and_leaves_nothing(tmp_path):
    import signal
    cache = tmp_path / "cache"
    env = {**os.environ, aot.CACHE_ENV: str(cache), aot.ENV: "on"}
    p = subprocess.Popen([sys.executable, "-c", "import swarmlog; swarmlog.main()", "record",
                          "-o", str(tmp_path / "t.mcap")], env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert "compiling swarmlog's kernels" in p.stderr.readline()
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert err.strip().splitlines() == ["interrupted before the recording started: nothing written"]
    assert sorted(x.name for x in cache.iterdir()) == [".lock"]  # no module, no note, no build
    assert not (tmp_path / "t.mcap").exists()
