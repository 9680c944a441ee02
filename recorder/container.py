"""The MCAP container in bulk, on top of the mcap library's record classes.

The mcap library writes and reads a file one Python call per record. For swarmlog's per-tick
channels that is the bottleneck: in the recording loop at N=20 the library's add_message took
about 11 us a tick, a fifth of a simulation step, and on reading, its per-record parsing was
two thirds of the decode time (measured, see docs/decisions.md). So the per-message records
are handled here in bulk: message records are appended to the open chunk by numba kernels and
chunks are split back into messages by one kernel pass; message indexes are built from arrays.
Every other record (header, schema, channel, metadata, chunk, chunk index, statistics, summary
offsets, data end, footer) is serialised and parsed by `mcap.records`. The robot-state
payload itself is recorder/wire.py's.

Files written here are checked by the mcap library's own reader (with CRCs) and by Foxglove's
TypeScript indexed reader in the test suite; the reader here reads files written by the mcap
library too (older swarmlog recordings, other tools' files for the error path).
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from io import BytesIO
from typing import BinaryIO

import numpy as np
import zstandard
from isal import isal_zlib
from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from numba import njit

from swarmlog.recorder.wire import max_payload, put_robot_states

MAGIC = b"\x89MCAP0\r\n"
OP_MESSAGE = int(Opcode.MESSAGE)  # plain ints: the kernels see them as constants
OP_MESSAGE_INDEX = int(Opcode.MESSAGE_INDEX)
RECORD_PREFIX = 9  # every record: opcode (1) + content length (8)
MESSAGE_FIXED = 22  # a message's content before its data: channel 2, sequence 4, log and publish time 8 + 8
MESSAGE_HEADER = RECORD_PREFIX + MESSAGE_FIXED
INDEX_ENTRY = 16  # a message-index entry: log time 8 + offset 8
TICK_MESSAGES = 4  # records a tick may write: robot states, fsm, messages, events
crc32 = isal_zlib.crc32  # the zlib CRC-32 MCAP uses, about 15x faster than zlib's here


# -- kernels: message records in a chunk buffer ---------------------------------------------
@njit(cache=True, inline="always")
def _u64(buf, pos, v):
    for b in range(8):
        buf[pos + b] = (v >> (8 * b)) & 0xFF


@njit(cache=True, inline="always")
def _read_u64(buf, pos):
    v = np.int64(0)
    for b in range(8):
        v |= np.int64(buf[pos + b]) << (8 * b)
    return v


@njit(cache=True)
def _message_header(buf, pos, idx, n, channel, log_time, length):
    """Opcode, record length, channel, sequence 0, log and publish time; index row n."""
    idx[n, 0] = channel
    idx[n, 1] = log_time
    idx[n, 2] = pos
    buf[pos] = OP_MESSAGE
    _u64(buf, pos + 1, length + MESSAGE_FIXED)
    buf[pos + 9] = channel & 0xFF
    buf[pos + 10] = channel >> 8
    for b in range(4):
        buf[pos + 11 + b] = 0
    _u64(buf, pos + 15, log_time)
    _u64(buf, pos + 23, log_time)


@njit(cache=True)
def _put_extra(buf, pos, idx, n, channel, log_time, data):
    """A message record holding `data` (bytes) unless it is empty; returns (pos, n)."""
    if len(data) == 0:
        return pos, n
    _message_header(buf, pos, idx, n, channel, log_time, len(data))
    p = pos + MESSAGE_HEADER
    for k in range(len(data)):
        buf[p + k] = data[k]
    return p + len(data), n + 1


@njit(cache=True)
def _put_tick(buf, pos, idx, n, channels, log_time, tick, x, y, theta, battery, buffer,
              state, fsm, messages, events):
    """One tick's message records in channel order: robot states, then the fsm, messages
    and events payloads (already encoded; empty ones are not written). Returns (pos, n)."""
    end = put_robot_states(buf, pos + MESSAGE_HEADER, tick, x, y, theta, battery, buffer, state)
    _message_header(buf, pos, idx, n, channels[0], log_time, end - pos - MESSAGE_HEADER)
    pos, n = end, n + 1
    pos, n = _put_extra(buf, pos, idx, n, channels[1], log_time, fsm)
    pos, n = _put_extra(buf, pos, idx, n, channels[2], log_time, messages)
    pos, n = _put_extra(buf, pos, idx, n, channels[3], log_time, events)
    return pos, n


@njit(cache=True, nogil=True)
def _split_chunk(buf, out):
    """Walk the records of an uncompressed chunk. Rows of `out`: opcode, start of the
    record's content, its length; for messages also channel and log time, and the content
    start moved past the message header. Returns the row count, or -1 - rows if a record
    overruns the chunk."""
    i, k, end = 0, 0, buf.size
    while i < end:
        if i + RECORD_PREFIX > end:
            return -1 - k
        length = _read_u64(buf, i + 1)
        if length < 0 or length > end - i - RECORD_PREFIX:
            return -1 - k
        op = buf[i]
        out[k, 0] = op
        out[k, 1] = i + RECORD_PREFIX
        out[k, 2] = length
        if op == OP_MESSAGE:
            if length < MESSAGE_FIXED:
                return -1 - k
            out[k, 3] = np.int64(buf[i + 9]) | (np.int64(buf[i + 10]) << 8)
            out[k, 4] = _read_u64(buf, i + 15)
            out[k, 1] = i + MESSAGE_HEADER
            out[k, 2] = length - MESSAGE_FIXED
        k += 1
        i += RECORD_PREFIX + length
    return k


@njit(cache=True, nogil=True)
def _group_messages(rows):
    """The message rows of a split chunk grouped by channel, file order kept within each:
    (rows of content start, length, log time; channel ids ascending; group bounds)."""
    top = 0
    for j in range(len(rows)):
        if rows[j, 0] == OP_MESSAGE and rows[j, 3] > top:
            top = rows[j, 3]
    count = np.zeros(top + 1, np.int64)
    k = 0
    for j in range(len(rows)):
        if rows[j, 0] == OP_MESSAGE:
            count[rows[j, 3]] += 1
            k += 1
    chans = np.flatnonzero(count)
    bounds = np.zeros(len(chans) + 1, np.int64)
    at = np.zeros(top + 1, np.int64)
    for g in range(len(chans)):
        at[chans[g]] = bounds[g]
        bounds[g + 1] = bounds[g] + count[chans[g]]
    out = np.empty((k, 3), np.int64)
    for j in range(len(rows)):
        if rows[j, 0] == OP_MESSAGE:
            q = at[rows[j, 3]]
            out[q, 0] = rows[j, 1]
            out[q, 1] = rows[j, 2]
            out[q, 2] = rows[j, 4]
            at[rows[j, 3]] = q + 1
    return out, chans, bounds, len(rows) - k


# -- writing --------------------------------------------------------------------------------
class McapWriter:
    """A chunked, zstd-compressed MCAP writer with summary, chunk and message indexes and
    statistics. Schemas and channels go in the data section before the first chunk; every
    finished chunk goes to the stream at once, followed by its message indexes."""

    def __init__(self, stream: BinaryIO, profile: str, library: str, chunk_size: int,
                 level: int):
        self._out = stream
        self._rb = RecordBuilder()
        self._cctx = zstandard.ZstdCompressor(level=level)
        self._chunk_size = chunk_size
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts = np.zeros(1, np.int64)  # messages per channel id
        self._buf = np.empty(chunk_size + (1 << 16), np.uint8)
        self._idx = np.empty((chunk_size // MESSAGE_HEADER + 2, 3), np.int64)
        self._pos = self._n = 0
        self._out.write(MAGIC)
        self._record(Header(profile, library))

    def _record(self, rec) -> int:
        """Write one record to the stream; returns its offset."""
        offset = self._out.tell()
        rec.write(self._rb)
        self._out.write(self._rb.end())
        return offset

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        s = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(s)
        self._record(s)
        return s.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str]) -> int:
        c = Channel(id=len(self._channels) + 1, topic=topic, message_encoding=message_encoding,
                    schema_id=schema_id, metadata=metadata)
        self._channels.append(c)
        self._counts = np.zeros(len(self._channels) + 1, np.int64)
        self._record(c)
        return c.id

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._finish_chunk()  # metadata records live between chunks
        offset = self._record(Metadata(name=name, metadata=data))
        self._metadata_indexes.append(MetadataIndex(offset=offset,
                                                    length=self._out.tell() - offset, name=name))

    def _room(self, messages: int, need: int) -> None:
        """Room in the open chunk for `messages` more index rows and `need` more bytes."""
        if self._n + messages > len(self._idx):
            self._finish_chunk()
        if self._pos + need > self._buf.size:
            grown = np.empty(max(2 * self._buf.size, self._pos + need), np.uint8)
            grown[:self._pos] = self._buf[:self._pos]
            self._buf = grown

    def add_message(self, channel: int, log_time: int, data: bytes) -> None:
        """One message record (the rare channels; an empty payload is not written)."""
        self._room(1, MESSAGE_HEADER + len(data))
        self._pos, self._n = _put_extra(self._buf, self._pos, self._idx, self._n, channel,
                                        log_time, data)
        if self._pos > self._chunk_size:
            self._finish_chunk()

    def add_tick(self, channels: np.ndarray, log_time: int, tick: int, x: np.ndarray,
                 y: np.ndarray, theta: np.ndarray, battery: np.ndarray, buffer: np.ndarray,
                 state: np.ndarray, fsm: bytes, messages: bytes, events: bytes) -> None:
        """A tick in one kernel call: its RobotStates message (from contiguous float32 x, y,
        theta, battery, uint16 buffer, uint8 state) and the fsm / messages / events
        payloads on channels[1:] (empty ones skipped). A chunk ends between ticks."""
        self._room(TICK_MESSAGES, TICK_MESSAGES * MESSAGE_HEADER + max_payload(len(state))
                   + len(fsm) + len(messages) + len(events))
        self._pos, self._n = _put_tick(self._buf, self._pos, self._idx, self._n, channels,
                                       log_time, tick, x, y, theta, battery, buffer, state,
                                       fsm, messages, events)
        if self._pos > self._chunk_size:
            self._finish_chunk()

    def _finish_chunk(self) -> None:
        if not self._n:
            return
        idx = self._idx[:self._n]
        data = self._buf[:self._pos].tobytes()
        times = idx[:, 1]
        t0, t1 = int(times.min()), int(times.max())
        self._counts += np.bincount(idx[:, 0], minlength=len(self._counts))
        compressed = self._cctx.compress(data)
        chunk = Chunk(compression="zstd", data=compressed, message_start_time=t0,
                      message_end_time=t1, uncompressed_crc=crc32(data),
                      uncompressed_size=len(data))
        start = self._record(chunk)
        length = self._out.tell() - start
        index_offsets = {}
        index_start = self._out.tell()
        # message indexes: one per channel in order of first appearance, entries in order
        channels, first = np.unique(idx[:, 0], return_index=True)
        for ch in channels[np.argsort(first)]:
            rows = idx[idx[:, 0] == ch][:, 1:]
            index_offsets[int(ch)] = self._out.tell()
            entries = INDEX_ENTRY * len(rows)  # after channel id (2) and array length (4)
            self._out.write(struct.pack("<BQHI", OP_MESSAGE_INDEX, 6 + entries, int(ch), entries))
            self._out.write(rows.astype("<u8").tobytes())
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=t0, message_end_time=t1, chunk_start_offset=start,
            chunk_length=length, message_index_offsets=index_offsets,
            message_index_length=self._out.tell() - index_start, compression="zstd",
            compressed_size=len(compressed), uncompressed_size=len(data)))
        self._pos = self._n = 0
        self._out.flush()  # a finished chunk reaches the OS at once: a SIGKILL keeps it

    def flush(self) -> None:
        """End the chunk in progress (if any) and hand everything to the OS."""
        self._finish_chunk()
        self._out.flush()

    def finish(self) -> None:
        self._finish_chunk()
        self._record(DataEnd(data_section_crc=0))
        summary_start = self._out.tell()
        rb = RecordBuilder()
        offsets = []

        def group(opcode, records):
            begin = rb.count
            for r in records:
                r.write(rb)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + begin,
                                         group_length=rb.count - begin))

        counts = {c.id: int(self._counts[c.id]) for c in self._channels}
        chunks = self._chunk_indexes
        group(Opcode.SCHEMA, self._schemas)
        group(Opcode.CHANNEL, self._channels)
        group(Opcode.STATISTICS, [Statistics(
            message_count=sum(counts.values()), schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=0,
            metadata_count=len(self._metadata_indexes), chunk_count=len(self._chunk_indexes),
            message_start_time=min((c.message_start_time for c in chunks), default=0),
            message_end_time=max((c.message_end_time for c in chunks), default=0),
            channel_message_counts={k: v for k, v in counts.items() if v})])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        offset_start = summary_start + rb.count
        for o in offsets:
            o.write(rb)
        summary = rb.end()
        crc = crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, offset_start),
                    crc32(summary))
        self._out.write(summary)
        self._record(Footer(summary_start=summary_start, summary_offset_start=offset_start,
                            summary_crc=crc))
        self._out.write(MAGIC)
        self._out.flush()


# -- reading --------------------------------------------------------------------------------
class McapDamage(Exception):
    """The file stops being readable here; everything before it is kept."""


class Refused(Exception):
    """Raised by a scan's `check_chunk` to refuse the whole file."""


@njit(cache=True, nogil=True)
def _gather(buf, rows):
    """Copy the payloads (rows of start, length) out of a chunk into one compact buffer;
    returns it and the rows in it."""
    out = np.empty(rows[:, 1].sum(), np.uint8)
    moved = np.empty((len(rows), 2), np.int64)
    p = 0
    for k in range(len(rows)):
        s, n = rows[k, 0], rows[k, 1]
        out[p:p + n] = buf[s:s + n]
        moved[k, 0] = p
        moved[k, 1] = n
        p += n
    return out, moved


@dataclass
class MessageSegments:
    """The messages of one channel: log times, and (unless a bulk decoder took them) their
    payloads, per chunk as a compact buffer and rows of (start, length)."""

    times: list[np.ndarray] = field(default_factory=list)
    segments: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)

    def add(self, buf: np.ndarray, rows: np.ndarray, keep: bool = True) -> None:
        """rows: (content start, content length, log time) in `buf`, a chunk."""
        self.times.append(rows[:, 2])
        if keep:
            self.segments.append(_gather(buf, rows))

    @property
    def count(self) -> int:
        return sum(len(t) for t in self.times)

    def log_times(self) -> np.ndarray:
        return np.concatenate(self.times) if self.times else np.zeros(0, np.int64)

    def payloads(self) -> Iterator[bytes]:
        for buf, rows in self.segments:
            for s, n in rows.tolist():
                yield buf[s:s + n].tobytes()


@dataclass
class Scan:
    """What one pass over a file found."""

    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    messages: dict[int, MessageSegments] = field(default_factory=dict)  # by channel id
    footer: bool = False
    problem: str = ""


def _parse(cls, content: memoryview, *extra):
    return cls.read(ReadDataStream(BytesIO(content)), *extra)


def _definition(out: Scan, op: int, content: memoryview) -> None:
    """File a schema or channel record (in the data section or inside a chunk); the first
    one with an id wins."""
    if op == Opcode.SCHEMA:
        sch = _parse(Schema, content)
        out.schemas.setdefault(sch.id, sch)
    else:
        c = _parse(Channel, content)
        out.channels.setdefault(c.id, c)


class _Opener:
    """Decompresses, checks and splits chunks into one reused buffer: it stays in cache and
    costs no fresh pages. What a chunk yields must be used before the next one is opened."""

    def __init__(self, chunks: list[Chunk]):
        size = max((c.uncompressed_size for c in chunks), default=0)
        self.buf = np.empty(size, np.uint8)
        self.rows = np.empty((size // RECORD_PREFIX + 1, 5), np.int64)
        self.zstd = zstandard.ZstdDecompressor()

    def _decompress(self, chunk: Chunk) -> np.ndarray:
        size = chunk.uncompressed_size
        out = self.buf[:size]
        if chunk.compression == "zstd":
            got = 0
            with self.zstd.stream_reader(chunk.data) as r:
                view = memoryview(out)
                while got < size:
                    k = r.readinto(view[got:])
                    if not k:
                        break
                    got += k
        elif chunk.compression in ("", "lz4"):
            if chunk.compression == "lz4":
                try:
                    import lz4.frame  # the mcap library's optional dependency
                except ImportError:
                    raise McapDamage("lz4-compressed chunks need the lz4 package") from None
                data = lz4.frame.decompress(chunk.data)
            else:
                data = chunk.data
            got = len(data)
            if got == size:
                out[:] = np.frombuffer(data, np.uint8)
        else:
            raise McapDamage(f"unknown chunk compression {chunk.compression!r}")
        if got != size:
            raise McapDamage(f"a chunk holds {got} bytes, its record says {size}")
        if chunk.uncompressed_crc and crc32(out) != chunk.uncompressed_crc:
            raise McapDamage("a chunk fails its CRC check")
        return out

    def open(self, chunk: Chunk) -> tuple[np.ndarray, np.ndarray, str]:
        """(the chunk's bytes, its record rows, problem or "")."""
        try:
            buf = self._decompress(chunk)
        except McapDamage as e:
            return self.buf[:0], self.rows[:0], str(e)
        except Exception as e:  # noqa: BLE001 - zstd / lz4 errors on damaged data
            return self.buf[:0], self.rows[:0], f"{type(e).__name__}: {e}"
        k = _split_chunk(buf, self.rows)
        if k < 0:
            return buf, self.rows[:-1 - k], "a record inside a chunk overruns it"
        return buf, self.rows[:k], ""


_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, compression length


def _chunk(content: memoryview) -> Chunk:
    """A Chunk record whose data is a view into the file (mcap.records.Chunk.read copies it
    twice; the layout is the same)."""
    t0, t1, size, crc, n = _CHUNK_HEAD.unpack_from(content)
    at = _CHUNK_HEAD.size
    compression = bytes(content[at:at + n]).decode()
    (length,) = struct.unpack_from("<Q", content, at + n)
    data = content[at + n + 8:at + n + 8 + length]
    if len(data) != length:
        raise McapDamage("a chunk record is shorter than its data length says")
    return Chunk(compression=compression, data=data, message_start_time=t0,
                 message_end_time=t1, uncompressed_crc=crc, uncompressed_size=size)


def scan(data: bytes, check_chunk=None, bulk: dict | None = None, check_header=None) -> Scan:
    """Read every record of an MCAP file held in memory, in order, until the footer or the
    first damage. `check_header(header)` and `check_chunk(chunk)` may raise Refused: the
    header is checked as soon as it is read, a chunk before it is decompressed.
    `bulk` maps topics to decoders (`reserve(total_bytes, record_overhead)`, `add(chunk, rows)`) that take
    that channel's messages chunk by chunk while the chunk is in cache; other channels'
    payloads are kept in `Scan.messages`. Raises McapDamage only for the magic; later damage
    is reported in `Scan.problem`."""
    if data[:len(MAGIC)] != MAGIC:
        raise McapDamage("not an MCAP file (bad magic bytes)")
    out = Scan()
    view = memoryview(data)
    size, pos = len(data), len(MAGIC)
    chunks: list[Chunk] = []
    try:
        while pos < size:
            if pos + RECORD_PREFIX > size:
                raise EOFError("inside a record (killed while recording?)")
            op, length = struct.unpack_from("<BQ", data, pos)
            if length > size - pos - RECORD_PREFIX:
                raise EOFError("inside a record (killed while recording?)")
            content = view[pos + RECORD_PREFIX:pos + RECORD_PREFIX + length]
            pos += RECORD_PREFIX + length
            if op == Opcode.HEADER:
                out.header = _parse(Header, content)
                if check_header is not None:
                    check_header(out.header)
            elif op in (Opcode.SCHEMA, Opcode.CHANNEL):
                _definition(out, op, content)
            elif op == Opcode.METADATA:
                m = _parse(Metadata, content)
                out.metadata[m.name] = dict(m.metadata)
            elif op == Opcode.CHUNK:
                c = _chunk(content)
                if check_chunk is not None:
                    check_chunk(c)
                chunks.append(c)
            elif op == Opcode.MESSAGE:  # a message outside any chunk: a chunk of its own
                chunks.append(Chunk(compression="", data=bytes(view[pos - RECORD_PREFIX - length:pos]),
                                    message_start_time=0, message_end_time=0,
                                    uncompressed_crc=0, uncompressed_size=RECORD_PREFIX + length))
            elif op == Opcode.FOOTER:
                _parse(Footer, content)
                if data[pos:pos + len(MAGIC)] != MAGIC:
                    raise EOFError("after the footer, before the closing magic")
                out.footer = True
                break
            # message indexes, chunk indexes, statistics, summary offsets, attachments: the
            # reader needs none of them (it reads every chunk in file order)
    except Refused:
        raise
    except EOFError as e:
        out.problem = f"cut short {e}: read up to the last whole chunk"
    except McapDamage as e:
        out.problem = f"damaged ({e}): read up to the damage"
    except Exception as e:  # noqa: BLE001 - a damaged record must never become a traceback
        out.problem = f"damaged ({type(e).__name__}: {e}): read up to the damage"
    bulk = bulk or {}
    for decoder in bulk.values():
        decoder.reserve(sum(c.uncompressed_size for c in chunks), MESSAGE_HEADER)
    for buf, rows, problem in map(_Opener(chunks).open, chunks):
        try:
            _take(buf, rows, out, bulk)
        except Exception as e:  # noqa: BLE001 - a damaged record must never become a traceback
            problem = problem or f"a record in a chunk: {type(e).__name__}: {e}"
        if problem:  # the first damage in file order: nothing after it is used
            out.problem, out.footer = f"damaged ({problem}): read up to the damage", False
            break
    return out


def _take(buf: np.ndarray, rows: np.ndarray, out: Scan, bulk: dict) -> None:
    """File the records of one opened chunk: schemas and channels, then messages."""
    msgs, chans, bounds, others = _group_messages(rows)
    if others:
        for op, start, length in rows[rows[:, 0] != OP_MESSAGE][:, :3].tolist():
            if op in (Opcode.SCHEMA, Opcode.CHANNEL):
                _definition(out, op, memoryview(buf)[start:start + length])
    for ch, lo, hi in zip(chans.tolist(), bounds[:-1].tolist(), bounds[1:].tolist(),
                          strict=True):
        part = msgs[lo:hi]
        c = out.channels.get(ch)
        decoder = bulk.get(c.topic) if c is not None else None
        out.messages.setdefault(ch, MessageSegments()).add(buf, part, keep=decoder is None)
        if decoder is not None:
            decoder.add(buf, part)
