"""Shared test helpers: run a scenario, fingerprint its output."""

from __future__ import annotations

import hashlib

import numpy as np

from swarmlog.sim import Simulation, load_config
from swarmlog.sim.controllers.thesis.vocabulary import State
from swarmlog.sim.core.types import TickOutput


def tick_bytes(out: TickOutput) -> bytes:
    parts = [np.int64(out.tick).tobytes()]
    for a in (out.x, out.y, out.theta, out.battery, out.buffer, out.state):
        parts.append(np.ascontiguousarray(a).tobytes())
    parts.append(repr([(t.robot, int(t.src), int(t.dst), t.cause) for t in out.transitions]).encode())
    parts.append(repr([(m.msg, m.receiver, m.hop, m.status) for m in out.messages]).encode())
    parts.append(repr(out.events).encode())
    return b"".join(parts)


def run_digests(overrides: list[str], seed: int, path=None, max_ticks: int | None = None) -> list[str]:
    cfg = load_config(path, overrides, seed=seed)
    sim = Simulation(cfg)
    out = []
    for o in sim.run():
        out.append(hashlib.sha256(tick_bytes(o)).hexdigest())
        if max_ticks is not None and len(out) >= max_ticks:
            break
    return out


def run_sha(overrides: list[str], seed: int, path=None, max_ticks: int | None = None) -> str:
    """One sha256 over run_digests' per-tick digests (a run's ticks in one figure)."""
    return hashlib.sha256("".join(run_digests(overrides, seed, path, max_ticks)).encode()).hexdigest()


def run_all(overrides: list[str], seed: int = 0, path=None):
    cfg = load_config(path, overrides, seed=seed)
    sim = Simulation(cfg)
    outs = list(sim.run())
    return sim, outs


def ros2_file(path):
    """A small MCAP written by someone else (ROS 2 std_msgs/String via mcap-ros2-support)."""
    from mcap_ros2.writer import Writer
    with open(path, "wb") as f:
        w = Writer(f)
        schema = w.register_msgdef("std_msgs/String", "string data")
        for i in range(5):
            w.write_message("/chatter", schema, {"data": f"hi {i}"}, log_time=i)
        w.finish()
    return path


def check_invariants(sim, outs):
    """What every run must satisfy, from its own output: no overflow, every unit deposited
    exactly once, or lost with a robot (the log says so) and, with recovery on, noticed and
    then deposited again from a revisit; a completed run covered every cell and parked."""
    cap = sim.cfg.robots.buffer_capacity
    assert max(int(o.buffer.max()) for o in outs) <= cap, "buffer overflow"
    assert outs[-1].events[-1].kind == "run_end"
    assert sim.outcome in ("completed", "timeout", "all_dead")
    deposited = {d.cell: d.tick for d in sim.deposited}
    assert len(deposited) == len(sim.deposited), "a unit was deposited twice"
    events = [(o.tick, e) for o in outs for e in o.events]
    sensed = [e.get("cell") for _, e in events if e.kind == "blob_sensed"]
    lost = {e.get("cell"): t for t, e in events if e.kind == "data_lost"}
    noticed = {e.get("cell"): t for t, e in events if e.kind == "loss_noticed"}
    assert len(lost) == sum(1 for _, e in events if e.kind == "data_lost"), "a unit lost twice"
    assert set(noticed) <= set(lost), "a loss noticed that did not happen"
    for cell in set(deposited) & set(lost):  # lost, then recovered: noticed, then deposited again
        assert cell in noticed and lost[cell] <= noticed[cell] < deposited[cell]
    assert set(deposited) | set(lost) <= set(sensed)
    if sim.outcome == "completed":
        assert sim.cells.all_visited(), "completed without covering every cell"
        blobs = {int(c) for c in sim.world.blob_cells}
        assert set(deposited) | set(lost) == blobs == set(sensed)
        # sensed once, and once more per recovered unit
        assert len(sensed) == len(blobs) + len(set(deposited) & set(lost))
        if sim.cfg.recovery.enabled:
            assert set(lost) <= set(deposited), "a lost unit was never recovered"
        alive = sim.state != State.DEAD
        assert np.all(sim.state[alive] == State.TERMINATE)


def bomb(good, out, size: int, kind: str = "user"):
    """A decompression bomb inside the reader's old limits: a good recording's first chunk (its
    config and world), then one zstd chunk that really inflates to `size` bytes: a random record
    first (so the compression ratio stays under 2000:1), then empty records up to `size`:
    9-byte records of a user opcode (`kind="user"`), or empty /events messages (`"events"`);
    `"many_events"`: 40 such chunks of `size` each, every one under the records budget."""
    import struct

    import zstandard
    from mcap.reader import make_reader
    data = open(good, "rb").read()
    with open(good, "rb") as f:
        summary = make_reader(f).get_summary()
    first = summary.chunk_indexes[0]
    head = data[:first.chunk_start_offset + first.chunk_length]
    events = next(c.id for c in summary.channels.values() if c.topic == "/events")
    rng = np.random.default_rng(0)
    noise = rng.integers(0, 256, size // 1500, dtype=np.uint8).tobytes()
    body = bytearray(struct.pack("<BQ", 0x81, len(noise)) + noise)
    if kind == "user":
        rec = struct.pack("<BQ", 0x80, 0)
    elif kind == "many_events":  # ~190,000 a chunk: under the 200,000 budget
        rec = struct.pack("<BQHIQQ", 0x05, 22, events, 0, 0, 0)
    else:  # a message on /events with no data: channel, sequence, log and publish time
        rec = struct.pack("<BQHIQQ", 0x05, 22, events, 0, 0, 0)
    body += rec * ((size - len(body)) // len(rec))
    raw = bytes(body)
    comp = zstandard.ZstdCompressor(level=19).compress(raw)
    chunk = struct.pack("<QQQI", 0, 0, len(raw), 0) + struct.pack("<I", 4) + b"zstd" \
        + struct.pack("<Q", len(comp)) + comp
    record = struct.pack("<BQ", 0x06, len(chunk)) + chunk
    out.write_bytes(head + record * (40 if kind == "many_events" else 1))
    return out


def _default_sigint() -> None:
    import signal
    signal.signal(signal.SIGINT, signal.SIG_DFL)


# Popen keywords for a child that a test will Ctrl-C: SIGINT back to its default, as in a
# terminal (a test run started in the background inherits it ignored, and so would the child)
INTERRUPTIBLE = {"preexec_fn": _default_sigint}
