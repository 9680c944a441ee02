"""Damaged, foreign and hostile files; a fuzzer; configs that must fail cleanly; faults."""

import json
import math
import resource
import struct
import subprocess
import sys
import time
import tomllib
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from helpers import ros2_file
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.writer import Writer

from swarmlog import SwarmlogError
from swarmlog.metrics import compute
from swarmlog.recorder import writer as writer_mod
from swarmlog.recorder.reader import RecordingError, open_recording
from swarmlog.replay import replay
from swarmlog.session import record
from swarmlog.sim import load_config
from swarmlog.sim.config import STRATEGIES, ConfigError, config_dict, from_dict

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    d = tmp_path_factory.mktemp("corpus")
    record(load_config(None, ["robots.count=8"], seed=5), d / "good.mcap")
    return d / "good.mcap"


def _chunks(path: Path):
    with open(path, "rb") as f:
        s = make_reader(f).get_summary()
    return [(c.chunk_start_offset, c.chunk_length) for c in s.chunk_indexes]


def build_corpus(good: Path, out: Path) -> list[Path]:
    data = good.read_bytes()
    n = len(data)
    chunks = _chunks(good)
    rng = np.random.default_rng(0)
    files: dict[str, bytes] = {"good": data}  # the control: must open complete
    cuts = {5, 8, 20, 40, 100, n // 2, n - 1, n - 9, n - 40, chunks[-1][0] + chunks[-1][1]}
    for start, length in chunks:
        cuts |= {start, start + 1, start + 9, start + length // 2, start + length - 1, start + length}
    for c in sorted(x for x in cuts if 0 < x < n):
        files[f"cut_{c}"] = data[:c]
    for k, (start, length) in enumerate(chunks[1:4]):
        for j in range(3):
            pos = int(start + 40 + rng.integers(0, length - 40))
            b = bytearray(data)
            b[pos] ^= 1 << int(rng.integers(0, 8))
            files[f"flip_chunk{k}_{j}"] = bytes(b)
        for bit in (0, 30, 62):  # the chunk record's length field: small error, huge, absurd
            b = bytearray(data)
            length_field = struct.unpack_from("<Q", b, start + 1)[0] ^ (1 << bit)
            struct.pack_into("<Q", b, start + 1, length_field)
            files[f"flip_len{k}_{bit}"] = bytes(b)
        b = bytearray(data)  # the chunk claims 4 GB uncompressed
        struct.pack_into("<Q", b, start + 1 + 8 + 16, 4 * 1024**3)
        files[f"claim4g_{k}"] = bytes(b)
    for frac in (0.1, 0.5, 0.9):
        k = int(n * (1 - frac))
        files[f"zerotail_{int(frac * 100)}"] = data[:k] + b"\0" * (n - k)
    files["empty"] = b""
    files["text"] = b"hello, this is not a recording\n" * 10
    files["zeros_1mb"] = b"\0" * (1 << 20)
    files["magic_only"] = data[:8]
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, blob in files.items():
        p = out / f"{name}.mcap"
        p.write_bytes(blob)
        paths.append(p)
    paths.append(ros2_file(out / "ros2.mcap"))
    paths.append(_future_schema(out / "future.mcap"))
    paths.append(_many_channels(out / "channels.mcap"))
    return paths


def _future_schema(p: Path) -> Path:
    old = writer_mod.SCHEMA_VERSION
    writer_mod.SCHEMA_VERSION = old + 1
    try:
        record(load_config(None, ["robots.count=3", "run.time_limit=5"]), p)
    finally:
        writer_mod.SCHEMA_VERSION = old
    return p


def _many_channels(p: Path) -> Path:
    with open(p, "wb") as f:
        w = Writer(f)
        w.start(profile="swarmlog", library="hostile")
        sid = w.register_schema("x", "jsonschema", b"{}")
        for i in range(20_000):
            w.register_channel(f"/c{i}", "json", sid)
        w.finish()
    return p


def _check_one(p: Path, tmp: Path) -> str:
    """Open, measure and replay one file. Returns complete / incomplete / refused."""
    try:
        rec = open_recording(p)
    except RecordingError as e:
        msg = str(e)
        assert "\n" not in msg and msg.startswith(str(p)), msg
        return "refused"
    try:
        m = compute(rec)
        assert m.per_run["complete"] == rec.complete
        if rec.ticks:
            replay(p, save=tmp / "x.rrd")
    except SwarmlogError as e:  # e.g. no ticks to replay, or a channel that cannot be decoded
        assert "\n" not in str(e)
        return "refused-late"
    return "complete" if rec.complete else "incomplete"


def test_corpus_never_crashes_hangs_or_balloons(base, tmp_path):
    corpus = build_corpus(base, tmp_path / "corpus")
    outcomes = Counter()
    slowest = 0.0
    for p in corpus:
        t0 = time.perf_counter()
        outcomes[_check_one(p, tmp_path)] += 1
        slowest = max(slowest, time.perf_counter() - t0)
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    (tmp_path / "outcomes.json").write_text(json.dumps(dict(outcomes)))
    print(f"corpus {len(corpus)} files: {dict(outcomes)}; slowest {slowest:.2f} s; max rss {rss_mb:.0f} MB")
    assert len(corpus) >= 50
    assert outcomes["complete"] >= 1 and outcomes["incomplete"] >= 10 and outcomes["refused"] >= 10
    assert slowest < 30 and rss_mb < 2048


def test_cli_on_the_corpus(base, tmp_path):
    corpus = build_corpus(base, tmp_path / "corpus")
    r = subprocess.run([sys.executable, "-m", "swarmlog.cli", "metrics", str(tmp_path / "corpus"),
                        "-j", "1", "-o", str(tmp_path / "m.json")], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("error: ")]
    assert len(errors) >= 10 and all(ln.count(".mcap") >= 1 for ln in errors)
    pick = [p for p in corpus if p.stem in ("empty", "text", "ros2", "future", "channels", "claim4g_0",
                                             "flip_len0_62", "zerotail_50")]
    for p in pick:
        for args in (["info", str(p)], ["replay", str(p), "--save", str(tmp_path / "o.rrd")]):
            r = subprocess.run([sys.executable, "-m", "swarmlog.cli", *args], capture_output=True,
                               text=True, timeout=120)
            assert "Traceback" not in r.stderr, (p.name, r.stderr)
            if r.returncode != 0:
                assert len(r.stderr.strip().splitlines()) == 1, (p.name, r.stderr)


def test_hostile_claims_are_refused_quickly(base, tmp_path):
    corpus = {p.stem: p for p in build_corpus(base, tmp_path / "c")}
    for name, needle in (("channels", "channels"), ("claim4g_0", "claims"), ("future", "schema version")):
        t0 = time.perf_counter()
        with pytest.raises(RecordingError, match=needle):
            open_recording(corpus[name])
        assert time.perf_counter() - t0 < 5


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzz_reader_with_byte_mutations(base, tmp_path, data):
    """Random flips, cuts, insertions and overwrites: the reader answers or refuses, nothing else."""
    blob = bytearray(base.read_bytes())
    for _ in range(data.draw(st.integers(1, 4))):
        kind = data.draw(st.sampled_from(["flip", "cut", "insert", "overwrite"]))
        pos = data.draw(st.integers(0, max(0, len(blob) - 1)))
        if kind == "flip" and blob:
            blob[pos] ^= 1 << data.draw(st.integers(0, 7))
        elif kind == "cut":
            del blob[pos:]
        elif kind == "insert":
            blob[pos:pos] = data.draw(st.binary(min_size=1, max_size=16))
        else:
            chunk = data.draw(st.binary(min_size=1, max_size=16))
            blob[pos:pos + len(chunk)] = chunk
    p = tmp_path / "fuzz.mcap"
    p.write_bytes(bytes(blob))
    try:
        rec = open_recording(p)
        rec.robot_arrays(), rec.events(), rec.messages(), rec.fsm()
        compute(rec)
    except RecordingError as e:
        assert "\n" not in str(e)


# -- configs -----------------------------------------------------------------
THESIS = tomllib.loads((ROOT / "data/scenarios/thesis.toml").read_text())


def _paths(d, prefix=()):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _paths(v, prefix + (k,))
        else:
            yield prefix + (k,)


KEYS = sorted(_paths(THESIS))


@settings(max_examples=200, deadline=None)
@given(key=st.sampled_from(KEYS), value=st.one_of(
    st.text(max_size=5), st.integers(-10**6, -1), st.just(0), st.floats(allow_nan=True),
    st.lists(st.integers(), max_size=3), st.booleans(), st.dictionaries(st.text(max_size=3), st.integers(), max_size=2)))
def test_config_values_are_refused_by_name_or_kept_as_given(key, value):
    data = json.loads(json.dumps(THESIS))
    node = data
    for k in key[:-1]:
        node = node[k]
    node[key[-1]] = value
    try:
        cfg = from_dict(data)
    except ConfigError as e:
        msg = str(e)
        assert "\n" not in msg
        assert key[-1] in msg or key[0] in msg, (key, msg)
        return
    # accepted: then the resolved config holds exactly that value (nothing silently replaced)
    got = config_dict(cfg)
    for k in key:
        got = got[k]
    want = STRATEGIES[str(value)] if key == ("task", "strategy") else value
    assert got == want and isinstance(got, (list, tuple)) == isinstance(want, list), (key, value, got)
    assert math.isfinite(got) if isinstance(got, float) else True


@settings(max_examples=50, deadline=None)
@given(section=st.sampled_from(sorted(k for k in THESIS if isinstance(THESIS[k], dict))),
       name=st.text(alphabet="abcdefghij_", min_size=1, max_size=8))
def test_unknown_keys_are_named(section, name):
    data = json.loads(json.dumps(THESIS))
    if name in data[section]:
        return
    data[section][name] = 1
    with pytest.raises(ConfigError, match=f"{section}.{name}: unknown key"):
        from_dict(data)


@pytest.mark.parametrize("text", ["[robots\ncount = 3", "robots = 3\n[robots]\ncount=1", "\x00\x01"])
def test_malformed_toml_is_one_line(tmp_path, text):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    r = subprocess.run([sys.executable, "-m", "swarmlog.cli", "record", str(p), "-o", str(tmp_path / "x.mcap")],
                       capture_output=True, text=True)
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


def test_missing_scenario_file(tmp_path):
    r = subprocess.run([sys.executable, "-m", "swarmlog.cli", "record", str(tmp_path / "nope.toml")],
                       capture_output=True, text=True)
    assert r.returncode == 1 and "no such scenario file" in r.stderr


# -- faults -------------------------------------------------------------------
@settings(max_examples=8, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(loss=st.sampled_from([0.0, 0.1, 0.2, 0.3]), n=st.integers(8, 20), seed=st.integers(0, 999),
       mute=st.integers(0, 7), start=st.floats(0, 200))
def test_no_data_lost_under_loss_and_a_mute_robot(loss, n, seed, mute, start):
    cfg = load_config(None, [f"robots.count={n}", f"comm.loss={loss}",
                             f"faults=[{{robot={mute}, kind='mute', start={start}}}]"], seed=seed)
    from swarmlog.sim import Simulation
    sim = Simulation(cfg)
    outs = list(sim.run())
    faults = [e for o in outs for e in o.events if e.kind == "fault"]
    assert [(e.robot, e.get("kind")) for e in faults] == [(mute, "mute")]  # the log shows it
    assert sim.outcome == "completed" and sim.counters.units_lost == 0 and sim.counters.dead == 0
    assert sorted(c for c, *_ in sim.deposited) == sorted(int(c) for c in sim.world.blob_cells)


def test_a_fast_draining_robot_dies_and_its_data_is_reported_lost(tmp_path):
    # drain x25 from t=60 s: the battery check (which assumes the model's rate) cannot save it
    cfg = load_config(None, ["robots.count=10", "faults=[{robot=3, kind='drain', start=60.0, factor=25.0}]"],
                      seed=2)
    res = record(cfg, tmp_path / "f.mcap")
    m = compute(open_recording(tmp_path / "f.mcap"))
    assert m.per_run["dead_robots"] == res.counters.dead >= 1
    assert m.per_run["units_lost"] == res.counters.units_lost
    sensed, deposited = m.per_run["units_sensed"], m.per_run["units_deposited"]
    assert deposited + m.per_run["units_lost"] == sensed  # nothing vanishes unreported


def _scan_of(p: Path):
    """What a reader makes of a file: its one-line refusal, or its channels, counts, payload
    digests, robot arrays and problem."""
    import hashlib
    try:
        rec = open_recording(p)
    except RecordingError as e:
        return ("refused", str(e))
    payloads = {t: hashlib.sha256(b"".join(rec._payloads(t))).hexdigest()
                for t in sorted(rec.channels) if t != "/robots/state"}
    try:
        robots = {k: v.tobytes() for k, v in sorted(rec.robot_arrays().items())}
    except SwarmlogError as e:
        robots = str(e)
    return (rec.complete, rec.problem, {t: (c.count, c.first_ns, c.last_ns) for t, c in rec.channels.items()},
            payloads, robots)


def test_the_plain_and_the_compiled_walk_read_every_file_alike(base, tmp_path, monkeypatch):
    # a small file read by `swarmlog info` walks its chunks in Python (no numba to load);
    # a big one, or any process with numba loaded, in the compiled kernels: the same answer
    from swarmlog.recorder import walk
    corpus = [base, *build_corpus(base, tmp_path / "corpus")]
    seen = {}
    for mode in (False, True):
        monkeypatch.setattr(walk, "COMPILED", mode)
        seen[mode] = [_scan_of(p) for p in corpus]
    assert seen[False] == seen[True]
    assert sum(s[0] == "refused" for s in seen[False]) >= 10 and seen[False][0][0] is True
