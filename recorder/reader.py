"""Reading recordings: the only way replay/ and metrics/ see a run.

`open_recording(path)` reads the file once, in file order (chunk CRCs checked; see
recorder/walk.py), so a file cut short (killed recording) yields everything up to its last
complete chunk and is flagged incomplete. Channels are decoded lazily, on first use, into
numpy arrays and polars DataFrames.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from swarmlog import SwarmlogError
from swarmlog.recorder import stream, walk
from swarmlog.recorder.decode import (  # noqa: F401 - the reader's public decoders
    Batch,
    concat_arrays,
    decode_robots,
    decode_table,
    event_rows,
    robot_rows,
)
from swarmlog.recorder.schema import (
    CONFIG,
    DISK_FULL,
    EVENTS,
    FSM,
    MESSAGES,
    META_END,
    PROFILE,
    ROBOT_ARRAYS,
    ROBOTS,
    SCHEMA_VERSION,
    V1_FLAGS,
    V1_MEANING,
    WORLD,
    ChannelSpec,
)

if TYPE_CHECKING:  # loaded when first used: `swarmlog info` needs neither
    import polars as pl

    from swarmlog.recorder import wire

MAX_CHANNELS = 10_000
MAX_SCHEMA_BYTES = 16 * 1024 * 1024
MAX_CHUNK_BYTES = 64 * 1024 * 1024  # uncompressed; swarmlog writes 256 KiB chunks
MAX_CHUNK_RATIO = 2000  # zstd cannot expand a chunk more than this; a bigger claim is a lie
IN_MEMORY_BYTES = 512 * 1024 * 1024  # chunks claiming more in all: read a chunk at a time
TICK_CHANNELS = (FSM.topic, MESSAGES.topic, EVENTS.topic)  # at most one message a tick each


class RecordingError(SwarmlogError):
    """A file that is not a readable swarmlog recording."""


@dataclass
class ChannelInfo:
    topic: str
    schema: str
    encoding: str
    count: int = 0
    first_ns: int | None = None
    last_ns: int | None = None


@dataclass
class Recording:
    path: Path
    size: int
    header_library: str
    complete: bool
    problem: str  # why it is incomplete ("" when complete)
    config_record: dict
    world_json: bytes = field(repr=False)
    channels: dict[str, ChannelInfo]
    metadata: dict[str, dict[str, str]]
    _raw: dict[str, walk.MessageSegments] = field(repr=False, default_factory=dict)
    _robot_rows: wire.RobotRows | None = field(repr=False, default=None)
    _decoded: dict = field(repr=False, default_factory=dict)  # channel topic -> decoded
    _lazy: stream.Index | None = field(repr=False, default=None)  # big file: read chunk by chunk

    @property
    def lazy(self) -> bool:
        """Read chunk by chunk (a file over LAZY_BYTES): iter_batches() holds one chunk."""
        return self._lazy is not None

    # -- what the run was --
    @property
    def config(self) -> dict:
        return self.config_record["config"]

    @property
    def derived(self) -> dict:
        return self.config_record["derived"]

    @property
    def seed(self) -> int:
        return int(self.config_record["seed"])

    @property
    def dt(self) -> float:
        return float(self.derived["dt"])

    @property
    def n_robots(self) -> int:
        return int(self.derived["robots"])

    @cached_property
    def world(self) -> dict:
        """The world message (arena, stations, blobs, vocabulary), parsed on first use."""
        try:
            world = json.loads(self.world_json)
            world["vocabulary"]["states"]
        except (ValueError, KeyError, TypeError) as e:
            raise _fail(self.path, f"its /world message is not valid ({e})") from None
        return world

    @cached_property
    def vocabulary(self) -> dict:
        """The names behind the codes, and what each state means (`tasks`, `roles`, aligned
        with `states`); a schema-1 recording's meanings are the thesis's (schema.V1_MEANING)."""
        v = dict(self.world["vocabulary"])
        if "tasks" not in v:
            meaning = [V1_MEANING.get(s, (s, s)) for s in v["states"]]
            v["tasks"], v["roles"] = [m[0] for m in meaning], [m[1] for m in meaning]
            v["flags"] = [V1_FLAGS.get(s, []) for s in v["states"]]
        return v

    @property
    def controller(self) -> dict:
        """The controller that made the run: name and version (schema 1: the thesis's)."""
        return self.config_record.get("controller") or {
            "name": "thesis", "version": str(self.config_record.get("swarmlog_version", ""))}

    @property
    def state_names(self) -> list[str]:
        return self.vocabulary["states"]

    @cached_property
    def outcome(self) -> str:
        """completed / timeout / all_dead / interrupted, or incomplete when it never ended."""
        if self.lazy or self.complete:  # its end record says it (the run_end event's outcome)
            return self.metadata.get(META_END, {}).get("outcome", "incomplete")
        ends = event_rows(self.events(), "run_end")
        return ends[-1][2]["outcome"] if ends else "incomplete"

    @property
    def ticks(self) -> int:
        if self.lazy:
            return self.channels[ROBOTS.topic].count if ROBOTS.topic in self.channels else 0
        return len(self.robot_arrays()["tick"])

    @property
    def duration(self) -> float:
        return self.ticks * self.dt

    def get(self, key: str):
        """A resolved config value by dotted key (`robots.count`, `energy.level`), or KeyError."""
        node = self.config
        for part in key.split("."):
            if not isinstance(node, dict) or part not in node:
                raise KeyError(key)
            node = node[part]
        return node

    # -- channels, decoded on first use --
    def _channel(self, topic: str, decode):
        """`decode()` once per channel, cached; any failure becomes one RecordingError line."""
        if topic not in self._decoded:
            try:
                self._decoded[topic] = decode()
            except RecordingError:
                raise
            except Exception as e:  # noqa: BLE001 - a crafted file must not become a traceback
                raise RecordingError(f"{self.path}: the {topic} channel cannot be decoded "
                                     f"({type(e).__name__}: {e})") from None
        return self._decoded[topic]

    def _payloads(self, topic: str) -> list[bytes]:
        if self.lazy:
            return [p for _, by in self._chunks() for p in by.get(topic, [])]
        msgs = self._raw.get(topic)
        return list(msgs.payloads()) if msgs is not None else []

    def robot_arrays(self) -> dict[str, np.ndarray]:
        """Per-tick arrays of shape (ticks, robots) for x, y, theta, battery, buffer, state
        (of a big file, all of it in memory: iter_batches() reads it a chunk at a time)."""
        if self.lazy:
            return self._channel(ROBOTS.topic, lambda: concat_arrays(
                [dict(b.arrays, tick=b.ticks) for b in self.iter_batches()], self.n_robots))
        return self._channel(ROBOTS.topic, lambda: self._decoded_robots().arrays(self.n_robots))

    def _decoded_robots(self) -> wire.RobotRows:
        """The robot states, decoded while the file was read, or now from its payloads (a
        recording opened with robots=False)."""
        if self._robot_rows is None:
            raw = self._raw.get(ROBOTS.topic)
            self._robot_rows = robot_rows(raw.segments if raw is not None else ())
        return self._robot_rows

    def iter_batches(self) -> Iterator[Batch]:
        """The run in consecutive batches of whole ticks: robot arrays, events and messages.
        A small file is one batch; a big one a batch per chunk, read when it is asked for."""
        if not self.lazy:
            a = self.robot_arrays()
            yield Batch(a["tick"], {k: a[k] for k in ROBOT_ARRAYS}, self.events(), self.messages())
            return
        for arrays, payloads in self._chunks(robots=True):
            ev = decode_table(EVENTS, payloads.get(EVENTS.topic, []), self.vocabulary)
            msgs = decode_table(MESSAGES, payloads.get(MESSAGES.topic, []), self.vocabulary)
            yield Batch(arrays["tick"], {k: arrays[k] for k in ROBOT_ARRAYS}, ev, msgs)

    def _chunks(self, robots: bool = False) -> Iterator[tuple[dict, dict[str, list[bytes]]]]:
        """A big file's chunks one by one: (robot arrays (empty unless `robots`), payloads of
        the other channels by topic). Damage found on the way marks the recording incomplete."""
        index = self._lazy
        with open(self.path, "rb") as f:
            for buf, groups, problem in stream.iter_chunks(f, index):
                arrays, payloads = concat_arrays([], self.n_robots), {}
                for ch, rows in groups.items():
                    c = index.scan.channels.get(ch)
                    if c is None:
                        continue
                    if c.topic == ROBOTS.topic:
                        if robots:
                            arrays = decode_robots(buf, rows, self.n_robots)
                    else:
                        payloads[c.topic] = [buf[s:s + n].tobytes() for s, n, _ in rows.tolist()]
                if problem:
                    self.complete, self.problem = False, f"damaged ({problem}): read up to the damage"
                yield arrays, payloads

    def robot_states(self) -> pl.DataFrame:
        """Long format: one row per tick and robot. `state` is the index into `state_names`."""
        import polars as pl
        a = self.robot_arrays()
        t, n = a["x"].shape
        return pl.DataFrame({
            "tick": np.repeat(a["tick"], n), "robot": np.tile(np.arange(n, dtype=np.int32), t),
            "x": a["x"].ravel(), "y": a["y"].ravel(), "theta": a["theta"].ravel(),
            "battery": a["battery"].ravel(), "buffer": a["buffer"].ravel(),
            "state": a["state"].ravel(),
        })

    def _table(self, channel: ChannelSpec) -> pl.DataFrame:
        return self._channel(channel.topic, lambda: decode_table(
            channel, self._payloads(channel.topic), self.vocabulary))

    def fsm(self) -> pl.DataFrame:
        """One row per transition: tick, robot, src, dst (state names), cause."""
        return self._table(FSM)

    def messages(self) -> pl.DataFrame:
        """One row per send / delivery / drop: tick, id, type, sender, addressee, receiver,
        hop, status, sent_tick, payload (JSON)."""
        return self._table(MESSAGES)

    def events(self) -> pl.DataFrame:
        """One row per event: tick, kind, robot, data (JSON)."""
        return self._table(EVENTS)


def _fail(path: Path, why: str) -> RecordingError:
    return RecordingError(f"{path}: {why}")


LAZY_BYTES = 256 * 1024 * 1024  # files larger than this are read chunk by chunk


def open_recording(path: str | Path, lazy: bool | None = None, robots: bool = True) -> Recording:
    """Open a swarmlog MCAP file. Raises RecordingError with one clear line if it cannot.
    A file over LAZY_BYTES (or any with lazy=True) is indexed, not read: its data is read a
    chunk at a time as it is used, so memory stays bounded whatever the file's size. With
    robots=False the robot states are decoded only when asked for (`swarmlog info`)."""
    path = Path(path)
    if not path.exists():
        raise _fail(path, "no such file")
    if path.is_dir():
        raise _fail(path, "is a directory, not a recording")
    size = path.stat().st_size
    if size == 0:
        raise _fail(path, "empty file")
    try:
        if lazy or (lazy is None and size > LAZY_BYTES):
            return _open_lazy(path, size)
        with open(path, "rb") as f:
            data = f.read()
    except OSError as e:
        raise _fail(path, f"cannot be read ({e.strerror or e})") from None
    return _scan(path, data, robots)


def _check_chunk(chunk) -> None:
    """Refuse a chunk that claims an absurd size before anything is allocated for it."""
    claim = chunk.uncompressed_size
    if claim > MAX_CHUNK_BYTES:
        raise walk.Refused(f"a chunk claims {claim:,} bytes uncompressed, over the limit of "
                           f"{MAX_CHUNK_BYTES >> 20} MiB a chunk (swarmlog writes 256 KiB chunks): "
                           "refused")
    if claim > MAX_CHUNK_RATIO * max(len(chunk.data), 1):
        raise walk.Refused(f"a chunk claims {claim:,} bytes from {len(chunk.data):,}, more than "
                           f"zstd's {MAX_CHUNK_RATIO}:1: refused")


def _check_header(header) -> None:
    """Refuse another tool's file at its header, before any chunk is decompressed."""
    if header.profile != PROFILE:
        raise walk.Refused(f"not a swarmlog recording (MCAP profile {header.profile!r}, "
                             f"written by {header.library!r})")


def _check_definitions(path: Path, found: walk.Scan) -> None:
    if found.header is None:
        raise _fail(path, "not a readable MCAP file (no header record)")
    if len(found.channels) > MAX_CHANNELS:
        raise _fail(path, f"more than {MAX_CHANNELS} channels: refused")
    for sch in found.schemas.values():
        if len(sch.data) > MAX_SCHEMA_BYTES:
            raise _fail(path, f"schema {sch.name!r} is {len(sch.data)} bytes: refused")


def _channel_infos(found: walk.Scan, counts) -> dict[str, ChannelInfo]:
    """Per topic (the first channel on a topic is read): schema, encoding, message count and
    first and last log times from `counts(channel id) -> (count, first, last)`."""
    info: dict[str, ChannelInfo] = {}
    for cid, ch in found.channels.items():
        if ch.topic not in info:
            sch = found.schemas.get(ch.schema_id)
            info[ch.topic] = ChannelInfo(ch.topic, sch.name if sch else "", ch.message_encoding,
                                         *counts(cid))
    return info


def _recording(path: Path, size: int, found: walk.Scan, info: dict[str, ChannelInfo],
               cfg_raw: list[bytes], world_raw: list[bytes], **rest) -> Recording:
    """The checks every recording passes once its config and world are read."""
    metadata = found.metadata
    complete, problem = found.footer and not found.problem, found.problem
    if not cfg_raw or not world_raw:
        if problem:
            raise _fail(path, f"incomplete before its config and world were written: {problem}")
        raise _fail(path, "not a swarmlog recording (no /config or /world channel)")
    try:
        cfg = json.loads(cfg_raw[0])
        version = int(cfg["schema_version"])
    except (ValueError, KeyError, TypeError) as e:
        raise _fail(path, f"its /config or /world message is not valid ({e})") from None
    if version > SCHEMA_VERSION:
        raise _fail(path, f"written with schema version {version}; this swarmlog reads up to "
                          f"{SCHEMA_VERSION}: upgrade swarmlog")
    ticks = info[ROBOTS.topic].count if ROBOTS.topic in info else 0
    for topic in TICK_CHANNELS:
        if topic in info and info[topic].count > ticks + 1:
            raise _fail(path, f"{topic} holds {info[topic].count:,} messages for {ticks:,} ticks "
                              "(a swarmlog recording has at most one a tick): refused")
    end = metadata.get(META_END, {}).get("outcome")
    if complete and end is None:
        complete, problem = False, "the run never finished (no end record)"
    elif end == DISK_FULL:
        complete = False
        kept = int(metadata[META_END].get("end_tick", -1)) + 1
        problem = f"the disk filled up while recording: it holds the first {kept:,} ticks"
    if not complete and not problem:
        problem = "no footer: the file was not closed"
    return Recording(path=path, size=size, header_library=found.header.library,
                     complete=complete, problem=problem, config_record=cfg,
                     world_json=world_raw[0], channels=info, metadata=metadata, **rest)


def _scan(path: Path, data: bytes, robots_now: bool = True) -> Recording:
    robots = robot_rows() if robots_now else None  # decoding while each chunk is in cache
    try:
        found = walk.scan(data, _check_chunk, {ROBOTS.topic: robots} if robots else {},
                          _check_header, max_total=IN_MEMORY_BYTES)
    except walk.TooLarge:  # its chunks would decode to too much at once: a chunk at a time
        del data
        return _open_lazy(path, path.stat().st_size)
    except (walk.McapDamage, walk.Refused) as e:
        raise _fail(path, str(e)) from None
    _check_definitions(path, found)
    raw: dict[str, walk.MessageSegments] = {}

    def counts(cid: int):
        msgs = found.messages.get(cid, walk.MessageSegments())
        raw.setdefault(found.channels[cid].topic, msgs)
        t = msgs.log_times()
        return len(t), int(t[0]) if len(t) else None, int(t[-1]) if len(t) else None
    info = _channel_infos(found, counts)
    cfg_raw = list(raw[CONFIG.topic].payloads()) if CONFIG.topic in raw else []
    world_raw = list(raw[WORLD.topic].payloads()) if WORLD.topic in raw else []
    return _recording(path, len(data), found, info, cfg_raw, world_raw, _raw=raw,
                      _robot_rows=robots)


def _open_lazy(path: Path, size: int) -> Recording:
    """Index the file, then count what its chunks hold in one pass that keeps one chunk at a
    time (and the config and world): the counts are the chunks' own, as the in-memory walk's
    are, whatever the message indexes say."""
    with open(path, "rb") as f:
        try:
            index = stream.index_file(f, size, check_header=_check_header, check_chunk=_check_chunk)
            found = index.scan
            _check_definitions(path, found)
            first: dict[str, list[bytes]] = {}
            for buf, groups, problem in stream.iter_chunks(f, index):
                index.count(groups)
                for ch, rows in groups.items():
                    c = found.channels.get(ch)
                    if c is not None and c.topic in (CONFIG.topic, WORLD.topic) and c.topic not in first:
                        s, n, _ = rows[0].tolist()
                        first[c.topic] = [buf[s:s + n].tobytes()]
                if problem:
                    found.problem, found.footer = f"damaged ({problem}): read up to the damage", False
        except (walk.McapDamage, walk.Refused) as e:
            raise _fail(path, str(e)) from None
    info = _channel_infos(found, lambda cid: tuple(index.counts.get(cid, (0, None, None))))
    return _recording(path, size, found, info, first.get(CONFIG.topic, []),
                      first.get(WORLD.topic, []), _lazy=index)
