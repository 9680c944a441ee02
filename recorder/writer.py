"""MCAP writer: observes the simulator's per-tick output and writes the channels of the schema."""

from __future__ import annotations

import contextlib
import errno
import json
import os
from pathlib import Path

import numpy as np

from swarmlog import SwarmlogError, __version__, describe_os_error
from swarmlog.recorder import codec
from swarmlog.recorder.container import McapWriter
from swarmlog.recorder.schema import (
    CHANNELS,
    CONFIG,
    DISK_FULL,
    EVENTS,
    FSM,
    MESSAGES,
    META_END,
    META_RUN,
    PROFILE,
    ROBOTS,
    SCHEMA_VERSION,
    WORLD,
)
from swarmlog.sim.config import Config, config_dict, config_hash
from swarmlog.sim.core.controller import FLAGS, Vocabulary
from swarmlog.sim.core.types import ENGINE_EVENTS, STATUS_NAMES, Event, TickOutput
from swarmlog.sim.world.arena import World

LIBRARY = f"swarmlog {__version__}"


def vocabulary_record(v: Vocabulary) -> dict:
    """The names behind a recording's codes, as the /world message carries them, and what each
    state means: the task its time counts as (metrics) and the role the replay shows."""
    events = list(ENGINE_EVENTS) + [k for k in v.events if k not in ENGINE_EVENTS]
    return {"states": list(v.state_names), "tasks": [s.task for s in v.states],
            "roles": [s.role for s in v.states],
            "flags": [[f for f in FLAGS if getattr(s, f)] for s in v.states],
            "message_types": list(v.messages),
            "message_status": list(STATUS_NAMES), "event_kinds": events}
CHUNK_SIZE = 256 * 1024  # smaller chunks: a killed recording loses less
# ticks a recording that nothing reads per tick holds before writing them in one burst: the tick
# loop and the writer each run in stretches, not by turns (docs/decisions.md, "Speed")
HOLD_TICKS = 32
ZSTD_LEVEL = -1  # negative: no Huffman-coded literals, decodes 1.4x faster than level 3 for 8% more bytes


def _dumps(obj) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":")).encode()


def config_record(cfg: Config, controller) -> dict:
    return {
        "swarmlog_version": __version__,
        "controller": {"name": controller.name, "version": str(controller.version)},
        "schema_version": SCHEMA_VERSION,
        "seed": cfg.run.seed,
        "config_hash": config_hash(cfg),
        "config": config_dict(cfg),
        "derived": {
            "energy_capacity": cfg.derived.energy_capacity,
            "emin": cfg.derived.emin,
            "timeout_s": cfg.derived.timeout_s,
            "strategy_name": cfg.derived.strategy_name,
            "dt": cfg.run.dt,
            "robots": cfg.robots.count,
        },
    }


def world_record(world: World, cfg: Config, vocabulary: Vocabulary) -> dict:
    return {
        "side": world.side, "cell": world.cell, "grid": world.grid,
        "robot_radius": cfg.robots.radius,
        "sinks": world.sinks.tolist(), "docks": world.docks.tolist(),
        "exchange_points": world.exchange_points.tolist(), "slots": world.slots.tolist(),
        "exchange": cfg.task.exchange,  # "dynamic": the gatherers pick the points (events)
        "blobs": [{"cell": int(c), "x": float(p[0]), "y": float(p[1]), "colour": world.colours[k]}
                  for c, p, k in zip(world.blob_cells, world.blob_xy, world.blob_colour, strict=True)],
        "vocabulary": vocabulary_record(vocabulary),
    }


STARTING = ".starting"  # suffix of a recording whose config and world are not on disk yet


def starting_name(path: Path) -> Path:
    """Where a recording is written until its config and world are on disk."""
    return path.with_name(path.name + STARTING)


class RecordingWriter:
    """One MCAP file for one run, an observer of the run's ticks (`writer(out)`). Use as a
    context manager; `finish` (or `close`, as the driver calls it) writes the end record.

    The file appears under its name only once its config and world are on disk (written as
    `<name>.starting` and renamed): whatever stops the recording after that, the file is a
    readable recording; before it, there is no file by that name (an existing one is replaced
    only then).

    With `hold` > 1 the observer keeps up to that many ticks and writes them in one burst (on
    finishing, and on leaving the context, it writes what it holds first): for a writer no one
    reads per tick (a live view reads `last_encoded`). `write_tick` always writes at once."""

    def __init__(self, path: str | Path, cfg: Config, world: World, controller,
                 chunk_size: int = CHUNK_SIZE, hold: int = 1):
        self.path = Path(path)
        self.cfg = cfg
        self.dt_ns = int(round(cfg.run.dt * 1e9))
        starting = starting_name(self.path)
        # a buffer larger than the preamble (header, schemas, channels, metadata, config and
        # world): the file reaches the OS whole chunks at a time, flushed after each one
        self._file = open(starting, "wb", buffering=1 << 20)  # noqa: SIM115
        try:
            self._preamble(cfg, world, controller, chunk_size)
            os.replace(starting, self.path)
        except BaseException as e:
            _close_quietly(self._file)
            starting.unlink(missing_ok=True)
            if isinstance(e, OSError):
                raise WriteError(f"{describe_os_error(e, self.path)}: nothing recorded") from e
            raise
        self._tick_channels = np.array([self._ids[c.topic] for c in (ROBOTS, FSM, MESSAGES, EVENTS)],
                                       np.int64)
        self.last_tick = -1
        self.last_encoded: dict[str, bytes] = {}  # the last tick's fsm / messages / events payloads
        self.finished = False
        self.hold = max(1, hold)
        self._held: list[TickOutput] = []

    def _preamble(self, cfg: Config, world: World, controller, chunk_size: int) -> None:
        """Header, schemas, channels, the run's metadata, config and world, flushed."""
        self._w = McapWriter(self._file, PROFILE, LIBRARY, chunk_size, ZSTD_LEVEL)
        self._ids = {}
        for ch in CHANNELS:
            sid = self._w.register_schema(ch.schema_name, ch.schema_encoding, ch.schema_data())
            self._ids[ch.topic] = self._w.register_channel(ch.topic, ch.message_encoding, sid,
                                                           {"schema_version": str(SCHEMA_VERSION)})
        self.world = world_record(world, cfg, controller.vocabulary)  # /world, as readers see it
        rec = config_record(cfg, controller)
        self._w.add_metadata(META_RUN, {
            "config": json.dumps(rec["config"], sort_keys=True), "seed": str(cfg.run.seed),
            "swarmlog_version": __version__, "schema_version": str(SCHEMA_VERSION),
            "config_hash": rec["config_hash"], "scenario": cfg.name,
            "controller": f"{controller.name} {controller.version}",
        })
        self._put(CONFIG.topic, 0, _dumps(rec))
        self._put(WORLD.topic, 0, _dumps(self.world))
        self._w.flush()  # config and world in a chunk of their own: readable whatever comes after

    def _put(self, topic: str, tick: int, data: bytes) -> None:
        t = tick * self.dt_ns
        self._w.add_message(self._ids[topic], t, data)

    def write_tick(self, out: TickOutput) -> dict[str, bytes]:
        """Write one tick; returns (and keeps as `last_encoded`) the encoded messages of the
        fsm, messages and events channels written (the robot-state message is encoded
        straight into the chunk)."""
        enc = {}
        fsm = msgs = events = b""
        if out.transitions:
            fsm = enc[FSM.topic] = codec.encode_transitions(out)
        if out.messages:
            msgs = enc[MESSAGES.topic] = codec.encode_messages(out)
        if out.events:
            events = enc[EVENTS.topic] = codec.encode_events(out)
        try:
            self._w.add_tick(self._tick_channels, out.tick * self.dt_ns, out.tick, out.x, out.y,
                             out.theta, out.battery, out.buffer, out.state, fsm, msgs, events)
        except OSError as e:
            self._salvage(e)
        self.last_tick = out.tick
        self.last_encoded = enc
        return enc

    def __call__(self, out: TickOutput) -> None:
        """The observer: `out` held, and the held ticks written in turn once there are `hold`
        of them (each at once with `hold` 1)."""
        self._held.append(out)
        if len(self._held) >= self.hold:
            self._write_held()

    def _write_held(self) -> None:
        held, self._held = self._held, []
        for out in held:
            self.write_tick(out)

    def finish(self, outcome: str, end_tick: int) -> None:
        """Close the file with its summary (the ticks held written first). `interrupted` runs
        also get their run_end event."""
        if self.finished:
            return
        self._write_held()  # (a write that fails here ends the file: _salvage)
        try:
            if outcome == "interrupted":
                end = Event("run_end", -1, (("outcome", outcome), ("tick", end_tick),
                                            ("time", end_tick * self.cfg.run.dt)))
                self._put(EVENTS.topic, end_tick, codec.encode_event_list(end_tick, [end]))
            self._end(outcome, end_tick)
        except OSError as e:
            self._salvage(e)

    close = finish

    def _end(self, outcome: str, end_tick: int) -> None:
        self._w.add_metadata(META_END, {"outcome": outcome, "end_tick": str(end_tick),
                                        "duration_s": repr(end_tick * self.cfg.run.dt)})
        self._w.finish()
        self._file.close()
        self.finished = True

    def _salvage(self, err: OSError) -> None:
        """A write failed (a full disk, a quota, the device gone): cut the file back to its
        last whole chunk and, if there is room for it, end it there with an end record that
        says so (`swarmlog info`: INCOMPLETE, the disk filled up); else the cut file reads as
        killed while recording. Raises WriteError, one line naming the file and the cause."""
        _close_quietly(self._file)  # its buffer holds what did not fit: never let it land
        safe, ticks = self._w.safe_end, self._w.written(self._ids[ROBOTS.topic])
        os.truncate(self.path, safe)
        ended = False
        try:
            self._file = open(self.path, "r+b")  # noqa: SIM115
            self._file.seek(safe)
            self._w.resume_at_safe_end(self._file)
            self._end(DISK_FULL if err.errno in (errno.ENOSPC, errno.EDQUOT) else "write_failed",
                      max(ticks - 1, 0))
            ended = True
        except OSError:
            _close_quietly(self._file)
            os.truncate(self.path, safe)
        self.finished = True
        kept = f"readable, its first {ticks:,} ticks ({ticks * self.cfg.run.dt:.1f} s)" + (
            "" if ended else "; no room left for its end record")
        raise WriteError(f"{describe_os_error(err, self.path)} while recording: the file is {kept}")

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc) -> None:
        if self.finished:
            return
        with contextlib.suppress(WriteError):  # (the error that left the context comes first)
            self._write_held()  # as if written at once: a chunk they fill reaches the file
        if not self.finished:  # (a failed write ended it: _salvage)
            _close_quietly(self._file)  # leave what was written: readable up to its last chunk


class WriteError(SwarmlogError):
    """The recording could not be written on (disk full, read-only, gone)."""


def _close_quietly(f) -> None:
    """Close a file whose last write may have failed: a second failure (its buffer flushed
    again into a full disk) must not hide the first."""
    try:
        f.close()
    except OSError:
        pass
