"""The recording contract: determinism, round trip, conformance, crash safety, bad input."""

import contextlib
import hashlib
import json
import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import zstandard
from helpers import INTERRUPTIBLE, ros2_file
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, MessageIndex
from mcap.stream_reader import StreamReader
from mcap.writer import Writer
from mcap_protobuf.decoder import DecoderFactory

from swarmlog.recorder import codec, container, walk, wire
from swarmlog.recorder.reader import RecordingError, open_recording
from swarmlog.recorder.schema import CHANNELS, RobotStates
from swarmlog.recorder.writer import RecordingWriter
from swarmlog.recorder.writer import config_record as _config_record
from swarmlog.session import record
from swarmlog.sim import Simulation, load_config
from swarmlog.sim.controllers.thesis.vocabulary import STATE_NAMES
from swarmlog.sim.core.types import STATUS_NAMES, TickOutput

SMALL = ["robots.count=8"]
# a run the tests stop (kill, Ctrl-C) while it runs: every blob takes 100,000 s to sense, so
# no run can complete inside its first 100,000 simulated seconds (16 s of wall time at 6,000x
# real time; with 5,000 s the whole run took 1.8 s on a fast day, and a kill 2.5 s in found it
# ended). Sensing costs energy: a battery that outlasts it.
LONG = ["--set", "robots.count=30", "--set", "task.sense_time=100000",
        "--set", "run.time_limit=10000000", "--set", "energy.level=1000000.0"]


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """One small recording plus the simulator's in-memory output of the same run."""
    d = tmp_path_factory.mktemp("rec")
    cfg = load_config(None, SMALL, seed=3)
    outs: list[TickOutput] = []
    res = record(cfg, d / "run.mcap", observers=(outs.append,))
    sim = Simulation(cfg)
    for _ in sim.run():
        pass
    return res, outs, sim


def swarmlog(*args, **kw):
    return subprocess.run([sys.executable, "-m", "swarmlog.cli", *args], capture_output=True,
                          text=True, **kw)


def test_same_config_and_seed_give_identical_bytes(tmp_path, small_run):
    res, _, _ = small_run
    cfg = load_config(None, SMALL, seed=3)
    record(cfg, tmp_path / "again.mcap")
    assert sha(tmp_path / "again.mcap") == sha(res.path)
    p = swarmlog("record", "-q", "-o", str(tmp_path / "proc.mcap"), "--seed", "3",
                 "--set", "robots.count=8")
    assert p.returncode == 0, p.stderr
    assert sha(tmp_path / "proc.mcap") == sha(res.path)
    record(load_config(None, SMALL, seed=4), tmp_path / "other.mcap")
    assert sha(tmp_path / "other.mcap") != sha(res.path)


def test_a_writer_that_holds_ticks_writes_the_per_tick_writers_bytes(tmp_path, small_run):
    """Ticks held and written in bursts (the last on finishing) make the file the per-tick
    writer makes, also where chunks end inside a burst; a run that fails inside the context
    leaves the held ticks written too (40 held here, over the chunks they fill)."""
    _, outs, sim = small_run
    cfg = load_config(None, SMALL, seed=3)

    def write(name: str, hold: int, ticks: int, fail: bool = False) -> bytes:
        path = tmp_path / name
        with pytest.raises(RuntimeError) if fail else contextlib.nullcontext():
            with RecordingWriter(path, cfg, sim.world, sim.controller, chunk_size=4096,
                                 hold=hold) as w:
                for out in outs[:ticks]:
                    w(out)
                if fail:
                    raise RuntimeError("the run failed")
                w.close("completed", ticks - 1)
        return path.read_bytes()

    whole = write("each.mcap", 1, len(outs))
    for hold in (7, 32, len(outs) + 5):
        assert write(f"held{hold}.mcap", hold, len(outs)) == whole
    cut = write("each-cut.mcap", 1, 100, fail=True)
    assert write("held-cut.mcap", 60, 100, fail=True) == cut
    assert open_recording(tmp_path / "held-cut.mcap").ticks >= 75  # (chunks of ~25 ticks)


def test_what_reads_the_writer_per_tick_finds_each_tick_written(tmp_path):
    """A recording holds its ticks only when nothing else watches it: an attached observer
    (a live view reads the writer's last encoded messages) sees each tick written."""
    seen = []
    record(load_config(None, SMALL, seed=3), tmp_path / "a.mcap",
           attach=[lambda w: lambda out: seen.append(w.last_tick == out.tick)])
    assert len(seen) > 100 and all(seen)


def test_robot_state_kernel_matches_protobuf_library():
    """The writer's kernel gives the protobuf library's bytes (tick 0 omitted, multi-byte
    buffer varints), and the reader's bulk decoder reads them back exactly."""
    rng = np.random.default_rng(0)
    for n, tick in ((1, 0), (7, 1), (300, 123456), (50, 2**32 - 1)):
        x, y, th, b = (rng.random(n).astype(np.float32) for _ in range(4))
        buf = rng.integers(0, 65536 if n == 50 else 300, n).astype(np.uint16)
        st = rng.integers(0, 12, n).astype(np.uint8)
        lib = RobotStates(tick=tick, x=x, y=y, theta=th, battery=b, buffer=buf,
                          state=st.tobytes()).SerializeToString()
        assert wire.encode_robot_states(tick, x, y, th, b, buf, st) == lib
        rows = wire.RobotRows(codec.decode_robot_states_lib)
        rows.reserve(len(lib) * 4, 0)
        chunk = np.frombuffer(lib, np.uint8)
        rows.add(chunk, np.array([[0, len(lib), 0]], np.int64))
        got = rows.arrays(n)
        ref = codec.decode_robot_states_lib(lib)
        assert got["tick"][0] == ref[0] == tick
        for key, r in zip(("x", "y", "theta", "battery", "buffer", "state"), ref[1:], strict=True):
            assert np.array_equal(got[key][0], r) and got[key].dtype == r.dtype


def _library_messages(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    """Every message the mcap library's stream reader (CRCs on) yields before it stops."""
    out: dict[str, list] = {}
    channels = {}
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f, validate_crcs=True).records:
                if isinstance(rec, Channel):
                    channels[rec.id] = rec.topic
                elif isinstance(rec, Message):
                    out.setdefault(channels[rec.channel_id], []).append((rec.log_time, rec.data))
        except Exception:  # noqa: BLE001 - a cut file: what came before is the reference
            pass
    return out


def _our_messages(rec) -> dict[str, list[tuple[int, bytes]]]:
    out = {}
    for topic, msgs in rec._raw.items():
        if topic == "/robots/state":
            continue
        out[topic] = list(zip(msgs.log_times().tolist(), msgs.payloads(), strict=True))
    return {t: m for t, m in out.items() if m}


def test_reader_agrees_with_the_mcap_library(small_run, tmp_path):
    """Our bulk reader and the mcap library's stream reader give the same messages, on the
    whole file and on files cut at random points (a killed recording)."""
    res, _, _ = small_run
    data = res.path.read_bytes()
    rng = np.random.default_rng(5)
    for k, cut in enumerate([len(data), *rng.integers(100, len(data), 12).tolist()]):
        p = tmp_path / f"cut{k}.mcap"
        p.write_bytes(data[:cut])
        lib = _library_messages(p)
        if "/world" not in lib:  # cut inside the first chunk: nothing to read
            with pytest.raises(RecordingError, match="before its config and world"):
                open_recording(p)
            continue
        rec = open_recording(p)
        assert rec.complete == (cut == len(data))
        robots = lib.pop("/robots/state", [])
        assert _our_messages(rec) == {t: m for t, m in lib.items() if m}
        arrays = rec.robot_arrays()
        assert len(arrays["tick"]) == len(robots)
        for row, (t, blob) in enumerate(robots):
            tick, x, *_ = codec.decode_robot_states_lib(blob)
            assert arrays["tick"][row] == tick == t // 100_000_000
            assert np.array_equal(arrays["x"][row], x)


def test_message_indexes_point_at_their_messages(small_run):
    """Every message index entry (written from arrays, not by the library) names a message
    record of its channel at that offset in the decompressed chunk, with that log time."""
    res, outs, _ = small_run
    entries = 0
    chunk = None
    with open(res.path, "rb") as f:
        for rec in StreamReader(f, validate_crcs=True, emit_chunks=True).records:
            if isinstance(rec, Chunk):
                chunk = zstandard.ZstdDecompressor().decompress(
                    rec.data, max_output_size=rec.uncompressed_size)
            elif isinstance(rec, MessageIndex):
                for log_time, offset in rec.records:
                    op, _length, channel, _seq, t = struct.unpack_from("<BQHIQ", chunk, offset)
                    assert (op, channel, t) == (0x05, rec.channel_id, log_time)
                    entries += 1
    with open(res.path, "rb") as f:
        stats = make_reader(f).get_summary().statistics
    assert entries == stats.message_count  # config and world are indexed too
    assert stats.channel_message_counts[3] == len(outs)


def test_files_from_the_mcap_librarys_writer_read_back(small_run, tmp_path):
    """A recording rewritten by the mcap library's own Writer (schemas and channels inside
    chunks, robot states serialised by the protobuf library, one with an unknown field that
    sends it down the slow path) reads back to the same arrays and frames."""
    res, _, _ = small_run
    ours = open_recording(res.path)
    p = tmp_path / "library.mcap"
    with open(res.path, "rb") as f, open(p, "wb") as g:
        reader = make_reader(f)
        w = Writer(g, chunk_size=64 * 1024)
        w.start(profile=reader.get_header().profile, library="mcap python")
        ids = {}
        for i, (schema, channel, message) in enumerate(reader.iter_messages()):
            if channel.topic not in ids:
                sid = w.register_schema(schema.name, schema.encoding, schema.data)
                ids[channel.topic] = w.register_channel(channel.topic, channel.message_encoding,
                                                        sid, dict(channel.metadata))
            data = message.data
            if channel.topic == "/robots/state":
                m = RobotStates.FromString(data)
                data = m.SerializeToString() + (b"\x78\x01" if i == 50 else b"")  # field 15
            w.add_message(ids[channel.topic], message.log_time, data, message.publish_time)
        for m in reader.iter_metadata():
            w.add_metadata(m.name, m.metadata)
        w.finish()
    theirs = open_recording(p)
    assert theirs.complete
    for key, a in ours.robot_arrays().items():
        assert np.array_equal(theirs.robot_arrays()[key], a), key
    for frame in ("fsm", "messages", "events"):
        assert getattr(theirs, frame)().equals(getattr(ours, frame)())


def test_round_trip_equals_the_simulators_output(small_run):
    res, outs, sim = small_run
    rec = open_recording(res.path)
    assert rec.complete and rec.outcome == sim.outcome == "completed"
    a = rec.robot_arrays()
    assert np.array_equal(a["tick"], [o.tick for o in outs])
    for key in ("x", "y", "theta", "battery", "buffer", "state"):
        assert np.array_equal(a[key], np.stack([getattr(o, key) for o in outs])), key
    fsm = rec.fsm()
    want = [(o.tick, t.robot, STATE_NAMES[t.src], STATE_NAMES[t.dst], t.cause)
            for o in outs for t in o.transitions]
    assert list(fsm.iter_rows()) == want
    msgs = rec.messages()
    want_m = [(o.tick, m.msg.id, m.msg.sender, m.msg.addressee, m.receiver, m.hop,
               STATUS_NAMES[m.status], dict(m.msg.payload)) for o in outs for m in o.messages]
    got_m = [(r["tick"], r["id"], r["sender"], r["addressee"], r["receiver"], r["hop"],
              r["status"], json.loads(r["payload"])) for r in msgs.iter_rows(named=True)]
    assert got_m == want_m
    ev = rec.events()
    want_e = [(o.tick, e.kind, e.robot, dict(e.data)) for o in outs for e in o.events]
    got_e = [(r["tick"], r["kind"], r["robot"], json.loads(r["data"])) for r in ev.iter_rows(named=True)]
    assert got_e == want_e
    long = rec.robot_states()
    assert long.height == len(outs) * 8 and long.columns[:3] == ["tick", "robot", "x"]


def test_stock_mcap_reader_decodes_every_channel_with_crcs(small_run):
    res, outs, _ = small_run
    with open(res.path, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count > len(outs)
        assert {c.topic for c in summary.channels.values()} == {c.topic for c in CHANNELS}
        assert len(summary.chunk_indexes) >= 2
        counts = {}
        for _schema, channel, message, decoded in reader.iter_decoded_messages(
                topics=[c.topic for c in CHANNELS if c.message_encoding == "protobuf"]):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/robots/state":
                assert len(decoded.x) == 8 and decoded.tick == message.log_time // 100_000_000
        assert counts["/robots/state"] == len(outs)
        for schema, _channel, message in reader.iter_messages(topics=["/config", "/world"]):
            assert schema.encoding == "jsonschema" and json.loads(schema.data)["type"] == "object"
            json.loads(message.data)
        header = reader.get_header()
        assert header.library.startswith("swarmlog ") and header.profile == "swarmlog"
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert meta["swarmlog"]["seed"] == "3" and meta["swarmlog.end"]["outcome"] == "completed"


def test_log_time_is_tick_times_dt(small_run):
    res, outs, _ = small_run
    with open(res.path, "rb") as f:
        times = [m.log_time for _, c, m in make_reader(f).iter_messages(topics=["/robots/state"])]
    assert times == [o.tick * 100_000_000 for o in outs]


def test_info_json(small_run):
    res, outs, _ = small_run
    p = swarmlog("info", str(res.path), "--json")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["complete"] and s["outcome"] == "completed" and s["robots"] == 8 and s["seed"] == 3
    assert {c["topic"]: c["messages"] for c in s["channels"]}["/robots/state"] == len(outs)


def test_refuses_to_overwrite(small_run):
    res, _, _ = small_run
    p = swarmlog("record", "-q", "-o", str(res.path))
    assert p.returncode != 0 and "exists" in p.stderr and "Traceback" not in p.stderr


@pytest.mark.parametrize("batch", [0, 1])
def test_killed_recording_stays_readable(tmp_path, batch):
    """SIGKILL at 20 random moments (two batches of 10): every file opens, is flagged
    incomplete, and holds a gapless prefix of ticks."""
    rng = np.random.default_rng(11 + batch)
    seen_data = 0
    for k, delay in enumerate(rng.uniform(0.0, 2.5, size=10)):
        out = tmp_path / f"kill{k}.mcap"
        proc = subprocess.Popen([sys.executable, "-m", "swarmlog.cli", "record", "-q", "-o", str(out),
                                 *LONG], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        # the random moment counts from when recording started (the config and world are
        # flushed first), not from process start, which varies with the machine's load
        deadline = time.time() + 60
        while (not out.exists() or out.stat().st_size < 1000) and time.time() < deadline:
            time.sleep(0.02)
        time.sleep(delay)
        assert proc.poll() is None, "the run ended before it could be killed"
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        rec = open_recording(out)
        assert not rec.complete and rec.outcome == "incomplete"
        ticks = rec.robot_arrays()["tick"]
        assert np.array_equal(ticks, np.arange(len(ticks)))  # a gapless prefix
        seen_data += len(ticks) > 0
        if k < 2:
            p = swarmlog("info", str(out))
            assert p.returncode == 0 and "INCOMPLETE" in p.stdout and "Traceback" not in p.stderr
    assert seen_data >= 5


def _wait_for_ticks(out: Path, proc, timeout: float = 60) -> None:
    """Until the recording holds ticks: the file exists (config and world on disk) and has
    grown past them by a chunk."""
    deadline = time.time() + timeout
    while not out.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.02)
    start = out.stat().st_size
    while out.stat().st_size <= start and time.time() < deadline and proc.poll() is None:
        time.sleep(0.02)


def test_sigint_finishes_the_file_as_interrupted(tmp_path):
    out = tmp_path / "int.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "swarmlog.cli", "record", "-q", "-o", str(out),
                             *LONG], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            **INTERRUPTIBLE)
    _wait_for_ticks(out, proc)
    assert proc.poll() is None
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert stdout.startswith("interrupted")
    rec = open_recording(out)
    assert rec.complete and rec.outcome == "interrupted" and rec.ticks > 0


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL])
def test_a_recording_stopped_at_any_moment_is_readable_or_absent(tmp_path, sig):
    # from the process's first moments on (importing, compiling, writing the preamble): the
    # file under its name is a readable recording, or there is none; Ctrl-C always says so.
    # (Not in its first 0.3 s: the interpreter is still starting, its site module, which no
    # program's code controls, and a loaded machine takes that long.)
    rng = np.random.default_rng(5 if sig == signal.SIGINT else 6)
    # as a user starts it: the console script (swarmlog.console, whose first line is main)
    command = [sys.executable, "-c", "import swarmlog; swarmlog.console()"]
    for k, delay in enumerate(rng.uniform(0.3, 2.0, size=8)):
        out = tmp_path / f"stop{k}.mcap"
        proc = subprocess.Popen([*command, "record", "-q", "-o", str(out), *LONG],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                **INTERRUPTIBLE)
        time.sleep(delay)
        proc.send_signal(sig)
        stdout, stderr = proc.communicate(timeout=60)
        if sig == signal.SIGINT:
            assert proc.returncode == 130, (delay, stdout, stderr)
            assert "interrupted" in stdout + stderr and "Traceback" not in stderr, (delay, stderr)
        if out.exists():
            rec = open_recording(out)  # raises on an unreadable file
            assert rec.outcome in ("interrupted", "incomplete"), (delay, rec.outcome)
            assert swarmlog("info", str(out)).returncode == 0


@pytest.mark.parametrize("kind", ["missing", "empty", "text", "truncated_header", "ros2", "dir"])
def test_bad_input_is_one_clear_line(tmp_path, small_run, kind):
    p = tmp_path / "bad.mcap"
    if kind == "empty":
        p.write_bytes(b"")
    elif kind == "text":
        p.write_text("this is not an mcap file\n")
    elif kind == "truncated_header":
        p.write_bytes(small_run[0].path.read_bytes()[:20])
    elif kind == "ros2":
        ros2_file(p)
    elif kind == "dir":
        p.mkdir()
    r = swarmlog("info", str(p))
    assert r.returncode != 0
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    assert "Traceback" not in r.stderr
    with pytest.raises(RecordingError):
        open_recording(p)


def test_truncated_files_are_readable_prefixes(tmp_path, small_run):
    data = small_run[0].path.read_bytes()
    full = open_recording(small_run[0].path).ticks
    last = -1
    for cut in np.linspace(200, len(data) - 1, 12).astype(int):
        p = tmp_path / "cut.mcap"
        p.write_bytes(data[:cut])
        try:
            rec = open_recording(p)
        except RecordingError as e:
            assert "incomplete" in str(e) or "no header" in str(e)
            continue
        assert not rec.complete
        assert last <= rec.ticks <= full
        last = rec.ticks
    assert last > 0


def test_config_and_world_channels(small_run):
    rec = open_recording(small_run[0].path)
    assert rec.config["robots"]["count"] == 8 and rec.seed == 3
    assert rec.config_record["schema_version"] == 2 and len(rec.config_record["config_hash"]) == 16
    assert len(rec.world["blobs"]) == 50 and rec.world["sinks"] == [[6.5, 0.5]]
    assert rec.derived["energy_capacity"] == pytest.approx(2 * 2 * 15 * 2 ** 0.5)
    assert os.path.getsize(small_run[0].path) == rec.size
    # the controller, and what its states mean, travel in the file
    assert rec.controller["name"] == "thesis" and rec.metadata["swarmlog"]["controller"].startswith("thesis")
    v = rec.world["vocabulary"]
    assert len(v["tasks"]) == len(v["roles"]) == len(v["flags"]) == len(v["states"])
    assert v["tasks"][v["states"].index("to_exchange")] == "relayer"
    assert v["roles"][v["states"].index("terminate")] == "done"


def test_a_schema_1_recording_reads_with_the_thesis_meanings(tmp_path, monkeypatch):
    # schema 1 wrote the state names alone: the reader gives them the thesis's tasks and roles,
    # and the metrics come out as for the same run written now
    from swarmlog.metrics import compute
    from swarmlog.recorder import writer as w
    cfg = load_config(None, SMALL, seed=3)
    record(cfg, tmp_path / "v2.mcap")
    v2 = w.vocabulary_record
    monkeypatch.setattr(w, "SCHEMA_VERSION", 1)
    monkeypatch.setattr(w, "vocabulary_record", lambda v: {k: x for k, x in v2(v).items()
                                                           if k not in ("tasks", "roles", "flags")})
    monkeypatch.setattr(w, "config_record", lambda c, ctrl: {
        k: x for k, x in _config_record(c, ctrl).items() if k != "controller"})
    record(cfg, tmp_path / "v1.mcap")
    old, new = open_recording(tmp_path / "v1.mcap"), open_recording(tmp_path / "v2.mcap")
    assert "tasks" not in old.world["vocabulary"] and old.config_record["schema_version"] == 1
    assert old.vocabulary["tasks"] == new.vocabulary["tasks"]
    assert old.vocabulary["roles"] == new.vocabulary["roles"]
    assert old.controller["name"] == "thesis"
    a, b = compute(old), compute(new)
    assert a.per_robot.drop("robot").equals(b.per_robot.drop("robot"))


JS = Path(__file__).resolve().parent / "js"


@pytest.fixture(scope="session")
def foxglove_reader():
    """Foxglove's TypeScript MCAP reader, installed from npm into tests/js on first use."""
    if not (JS / "node_modules" / "@mcap" / "core").exists():
        r = subprocess.run(["npm", "ci", "--no-audit", "--no-fund"], cwd=JS, capture_output=True,
                           text=True, timeout=600)
        assert r.returncode == 0, f"npm ci failed: {r.stderr[-2000:]}"
    return JS / "read_mcap.cjs"


def test_foxglove_typescript_reader_decodes_every_channel(small_run, foxglove_reader):
    res, outs, _ = small_run
    r = subprocess.run(["node", str(foxglove_reader), str(res.path)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    rec = open_recording(res.path)
    assert got["counts"] == {t: c.count for t, c in rec.channels.items() if c.count}
    assert got["lastTick"] == outs[-1].tick
    assert got["robotsFirst"] == {"x": 8, "stateBytes": 8}
    assert got["configSeed"] == 3 and got["blobs"] == 50 and got["profile"] == "swarmlog"


def test_messages_larger_than_a_chunk(tmp_path):
    """A tick whose robot-state message outgrows the chunk buffer (N = 30,000 at 4 KiB chunks):
    the writer grows its buffer, every chunk holds one tick, the reader gets them all back."""
    rng = np.random.default_rng(2)
    n, ticks = 30_000, 3
    p = tmp_path / "big.mcap"
    rows = []
    with open(p, "wb") as f:
        w = container.McapWriter(f, "swarmlog", "test", chunk_size=4096, level=-1)
        sid = w.register_schema("swarmlog.RobotStates", "protobuf", b"")
        ids = np.array([w.register_channel(t, "protobuf", sid, {}) for t in ("/r", "/f", "/m", "/e")])
        for t in range(ticks):
            x, y, th, b = (rng.random(n).astype(np.float32) for _ in range(4))
            buf = rng.integers(0, 1000, n).astype(np.uint16)
            st = rng.integers(0, 12, n).astype(np.uint8)
            rows.append((x, buf, st))
            w.add_tick(ids, t * 100, t, x, y, th, b, buf, st, b"", b"\x08\x01" if t == 1 else b"", b"")
        w.finish()
    with open(p, "rb") as f:
        summary = make_reader(f, validate_crcs=True).get_summary()
    assert summary.statistics.chunk_count == ticks
    assert summary.statistics.channel_message_counts == {1: ticks, 3: 1}
    decoder = wire.RobotRows(codec.decode_robot_states_lib)
    found = walk.scan(p.read_bytes(), None, {"/r": decoder})
    assert found.footer and not found.problem
    got = decoder.arrays(n)
    for t, (x, buf, st) in enumerate(rows):
        assert np.array_equal(got["x"][t], x) and np.array_equal(got["buffer"][t], buf)
        assert np.array_equal(got["state"][t], st) and got["tick"][t] == t
    assert list(found.messages[3].payloads()) == [b"\x08\x01"]


def test_wire_field_numbers_are_the_schemas():
    from swarmlog.recorder.schema import field_number
    for name in ("tick", "x", "y", "theta", "battery", "buffer", "state"):
        assert getattr(wire, f"F_{name.upper()}") == field_number("RobotStates", name), name


def test_a_big_file_is_read_chunk_by_chunk_with_the_same_results(tmp_path):
    """Over LAZY_BYTES a recording is indexed, not read: it holds no chunk data, hands out a
    batch per chunk, and every channel, metric and replay equals the in-memory reading."""
    from swarmlog.metrics import compute
    from swarmlog.recorder.info import summarize
    from swarmlog.replay import replay
    cfg = load_config(None, ["robots.count=12", "comm.loss=0.1"], seed=3)
    path = tmp_path / "r.mcap"
    record(cfg, path)
    whole, lazy = open_recording(path), open_recording(path, lazy=True)
    assert lazy.lazy and not whole.lazy and lazy._raw == {} and lazy._robot_rows is None
    batches = list(lazy.iter_batches())
    assert len(batches) > 3 and max(len(b.ticks) for b in batches) < whole.ticks / 3
    assert np.array_equal(np.concatenate([b.ticks for b in batches]), np.arange(whole.ticks))
    a, b = whole.robot_arrays(), lazy.robot_arrays()
    assert all(np.array_equal(a[k], b[k]) for k in a)
    for ch in ("events", "messages", "fsm"):
        assert getattr(whole, ch)().equals(getattr(lazy, ch)()), ch
    s1, s2 = summarize(whole), summarize(lazy)
    assert {k: v for k, v in s1.items() if k != "path"} == {k: v for k, v in s2.items() if k != "path"}
    m1, m2 = compute(whole), compute(lazy)
    assert m1.per_run == m2.per_run and m1.coverage.equals(m2.coverage)
    for c in m1.per_robot.columns:
        np.testing.assert_allclose(m1.per_robot[c].to_numpy(), m2.per_robot[c].to_numpy(), rtol=1e-12)
    from test_replay import read_rrd

    import swarmlog.recorder.reader as reader_mod
    replay(path, save=tmp_path / "whole.rrd")
    old = reader_mod.LAZY_BYTES
    reader_mod.LAZY_BYTES = 0  # replay opens the file itself: make it lazy
    try:
        replay(path, save=tmp_path / "lazy.rrd")
    finally:
        reader_mod.LAZY_BYTES = old
    w, z = read_rrd(tmp_path / "whole.rrd"), read_rrd(tmp_path / "lazy.rrd")
    assert set(w) == set(z)
    for ent in w:
        for comp, (ticks, values) in w[ent].items():
            mine = sorted(zip(z[ent][comp][0], map(repr, z[ent][comp][1]), strict=True))
            assert sorted(zip(ticks, map(repr, values), strict=True)) == mine, (ent, comp)


def test_a_cut_big_file_is_read_up_to_its_last_whole_chunk(tmp_path):
    cfg = load_config(None, ["robots.count=12"], seed=3)
    path = tmp_path / "r.mcap"
    record(cfg, path)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    whole, lazy = open_recording(cut), open_recording(cut, lazy=True)
    assert not lazy.complete and lazy.outcome == "incomplete" == whole.outcome
    assert lazy.ticks == whole.ticks > 0
    assert np.array_equal(lazy.robot_arrays()["x"], whole.robot_arrays()["x"])


@pytest.mark.parametrize("pairs", [
    (("b", 1), ("a", -0.0), ("c", 1e16), ("d", float("nan")), ("e", float("-inf"))),
    (("unit", (3, 17)), ("who", "ré\u2603"), ("ok", True), ("none", None), ("n", 2**70)),
    (("nested", {"z": [1.5, {"y": 0.1}], "a": ()}),),
    (),
])
def test_payload_text_is_json_dumps_text(pairs):
    """The codec's JSON for payloads and event data (an encoder built once) is the text
    json.dumps(sort_keys=True, separators=(",", ":")) writes, which recordings have always held."""
    from swarmlog.recorder.codec import _json
    assert _json(pairs) == json.dumps(dict(pairs), sort_keys=True, separators=(",", ":"))


def _same_table(channel, raw, vocabulary):
    """decode_table and its one-by-one reference: the same frame, or the same error (its text
    too: a reader's one line quotes it)."""
    from swarmlog.recorder.decode import decode_table, decode_table_one_by_one
    try:
        want = decode_table_one_by_one(channel, raw, vocabulary)
    except Exception as e:  # noqa: BLE001
        with pytest.raises(type(e)) as got:
            decode_table(channel, raw, vocabulary)
        assert str(got.value) == str(e)
        return None
    got = decode_table(channel, raw, vocabulary)
    assert got.equals(want) and got.schema == want.schema
    return got


def test_the_joined_parse_of_a_table_channel_is_the_one_by_one_decode(small_run):
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    from swarmlog.recorder.schema import CLASSES
    from swarmlog.recorder.writer import EVENTS, FSM, MESSAGES
    rec = open_recording(small_run[0].path)
    raws = {ch: rec._payloads(ch.topic) for ch in (FSM, MESSAGES, EVENTS)}
    for ch, raw in raws.items():  # the recording's channels, whole: rows with their ticks
        frame = _same_table(ch, raw, rec.vocabulary)
        assert frame.height > len(raw) > 10 and frame["tick"].is_sorted()
    bad_text = CLASSES["Events"](tick=7, kind=["x"], robot=[1], data=["{}"]).SerializeToString()
    bad_text = bad_text.replace(b"{}", b"\xff\xfe")  # not UTF-8: only the full parse refuses it
    assert _same_table(EVENTS, [raws[EVENTS][0], bad_text], rec.vocabulary) is None

    @settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck))
    @given(st.sampled_from(list(raws)), st.data())
    def damaged(ch, data):
        raw = list(raws[ch][:data.draw(st.integers(0, 12))])
        for _ in range(data.draw(st.integers(0, 3))):  # cut, flip or insert bytes in some
            if not raw:
                break
            k = data.draw(st.integers(0, len(raw) - 1))
            b = bytearray(raw[k])
            at = data.draw(st.integers(0, len(b)))
            op = data.draw(st.sampled_from(["cut", "flip", "insert", "tick"]))
            if op == "cut":
                b = b[:at]
            elif op == "flip" and b:
                b[min(at, len(b) - 1)] ^= data.draw(st.integers(1, 255))
            elif op == "insert":
                b[at:at] = data.draw(st.binary(min_size=1, max_size=6))
            elif data.draw(st.booleans()):  # the tick written twice: the last one counts
                b = b"\x08\x05" + bytes(b)
            elif raw[k] == raws[ch][k]:  # tick 0 (of an intact message), which is not written
                m = CLASSES[ch.message].FromString(raw[k])
                m.tick = 0
                b = m.SerializeToString()
            raw[k] = bytes(b)
        _same_table(ch, raw, rec.vocabulary)

    damaged()
