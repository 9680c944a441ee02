"""MCAP I/O in bulk, on top of the mcap library's record classes.

The mcap library writes and reads a file one Python call per record. For swarmlog's per-tick
channels that is the bottleneck: in the recording loop at N=20 the library's add_message took
about 11 us a tick, a fifth of a simulation step, and on reading, its per-record parsing was
two thirds of the decode time (measured, see docs/decisions.md). So the two per-message
records are handled here in bulk: message records are appended to the open chunk by numba
kernels and chunks are split back into messages by one kernel pass; message indexes are
built from arrays. Every other record (header, schema, channel, metadata, chunk, chunk index,
statistics, summary offsets, data end, footer) is serialised and parsed by `mcap.records`.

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

MAGIC = b"\x89MCAP0\r\n"
MESSAGE_HEADER = 31  # opcode 1 + length 8 + channel 2 + sequence 4 + log time 8 + publish time 8
crc32 = isal_zlib.crc32  # the zlib CRC-32 MCAP uses, about 15x faster than zlib's here


# -- kernels: message records in a chunk buffer ---------------------------------------------
@njit(cache=True, inline="always")
def _u64(buf, pos, v):
    for b in range(8):
        buf[pos + b] = (v >> (8 * b)) & 0xFF


@njit(cache=True, inline="always")
def _varint(buf, pos, v):
    while v >= 0x80:
        buf[pos] = (v & 0x7F) | 0x80
        v >>= 7
        pos += 1
    buf[pos] = v
    return pos + 1


@njit(cache=True)
def _message_header(buf, pos, idx, n, channel, log_time, length):
    """Opcode, record length, channel, sequence 0, log and publish time; index row n."""
    idx[n, 0] = channel
    idx[n, 1] = log_time
    idx[n, 2] = pos
    buf[pos] = 0x05
    _u64(buf, pos + 1, length + 22)
    buf[pos + 9] = channel & 0xFF
    buf[pos + 10] = channel >> 8
    for b in range(4):
        buf[pos + 11 + b] = 0
    _u64(buf, pos + 15, log_time)
    _u64(buf, pos + 23, log_time)


@njit(cache=True)
def _packed_bytes(buf, pos, number, data):
    """A length-delimited protobuf field holding `data` (omitted when empty, as proto3 does)."""
    if data.size == 0:
        return pos
    buf[pos] = (number << 3) | 2
    pos = _varint(buf, pos + 1, data.size)
    buf[pos:pos + data.size] = data
    return pos + data.size


@njit(cache=True)
def _put_robot_states(buf, pos, idx, n, channel, log_time, tick, x, y, theta, battery,
                      buffer, state):
    """The RobotStates message (proto3 wire format, packed fields) as one message record:
    the same bytes as the protobuf library's deterministic serialisation (a test checks it).
    x, y, theta, battery are float32, buffer uint16, state uint8."""
    start = pos
    p = pos + MESSAGE_HEADER
    if tick:
        buf[p] = 0x08
        p = _varint(buf, p + 1, tick)
    p = _packed_bytes(buf, p, 2, x.view(np.uint8))
    p = _packed_bytes(buf, p, 3, y.view(np.uint8))
    p = _packed_bytes(buf, p, 4, theta.view(np.uint8))
    p = _packed_bytes(buf, p, 5, battery.view(np.uint8))
    if buffer.size:
        length = 0
        for v in buffer:
            length += 1 if v < 0x80 else (2 if v < 0x4000 else 3)
        buf[p] = 0x32
        p = _varint(buf, p + 1, length)
        for v in buffer:
            p = _varint(buf, p, v)
    p = _packed_bytes(buf, p, 7, state)
    _message_header(buf, start, idx, n, channel, log_time, p - start - MESSAGE_HEADER)
    return p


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
    pos = _put_robot_states(buf, pos, idx, n, channels[0], log_time, tick, x, y, theta,
                            battery, buffer, state)
    n += 1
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
        if i + 9 > end:
            return -1 - k
        length = np.int64(0)
        for b in range(8):
            length |= np.int64(buf[i + 1 + b]) << (8 * b)
        if length < 0 or length > end - i - 9:
            return -1 - k
        op = buf[i]
        out[k, 0] = op
        out[k, 1] = i + 9
        out[k, 2] = length
        if op == 0x05:
            if length < 22:
                return -1 - k
            out[k, 3] = np.int64(buf[i + 9]) | (np.int64(buf[i + 10]) << 8)
            t = np.int64(0)
            for b in range(8):
                t |= np.int64(buf[i + 15 + b]) << (8 * b)
            out[k, 4] = t
            out[k, 1] = i + MESSAGE_HEADER
            out[k, 2] = length - 22
        k += 1
        i += 9 + length
    return k


@njit(cache=True, nogil=True)
def _group_messages(rows):
    """The message rows of a split chunk grouped by channel, file order kept within each:
    (rows of content start, length, log time; channel ids ascending; group bounds)."""
    top = 0
    for j in range(len(rows)):
        if rows[j, 0] == 0x05 and rows[j, 3] > top:
            top = rows[j, 3]
    count = np.zeros(top + 1, np.int64)
    k = 0
    for j in range(len(rows)):
        if rows[j, 0] == 0x05:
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
        if rows[j, 0] == 0x05:
            q = at[rows[j, 3]]
            out[q, 0] = rows[j, 1]
            out[q, 1] = rows[j, 2]
            out[q, 2] = rows[j, 4]
            at[rows[j, 3]] = q + 1
    return out, chans, bounds, len(rows) - k


@njit(cache=True, inline="always")
def _read_varint(buf, i, end):
    v = np.int64(0)
    shift = 0
    while i < end and shift < 64:
        b = buf[i]
        i += 1
        v |= np.int64(b & 0x7F) << shift
        if b < 0x80:
            return v, i
        shift += 7
    return -1, -1


@njit(cache=True, nogil=True)
def _decode_robot_rows(buf, rows, n, floats, buffer, state, ticks, row0):
    """Decode RobotStates messages (rows of content start, length) straight into rows
    row0.. of the output arrays.

    `floats` is (4, T, N) float32 (x, y, theta, battery). Returns -1 when all decoded, else
    the index of the first message not in the expected shape (the caller decodes that one
    the slow way)."""
    for m in range(len(rows)):
        i = rows[m, 0]
        end = i + rows[m, 1]
        r = row0 + m
        tick = 0
        seen = 0
        while i < end:
            key, i = _read_varint(buf, i, end)
            if key < 0:
                return m
            number, wire = key >> 3, key & 7
            if number == 1 and wire == 0:
                tick, i = _read_varint(buf, i, end)
                if tick < 0:
                    return m
                continue
            if wire != 2 or number < 2 or number > 7:
                return m
            size, i = _read_varint(buf, i, end)
            if size < 0 or size > end - i:
                return m
            if number <= 5:
                if size != 4 * n:
                    return m
                floats[number - 2, r, :] = buf[i:i + size].view(np.float32)
            elif number == 6:
                if size == n:  # every count below 128: one byte each
                    for q in range(n):
                        if buf[i + q] >= 0x80:
                            return m
                        buffer[r, q] = buf[i + q]
                else:
                    j, stop = i, i + size
                    for q in range(n):
                        v, j = _read_varint(buf, j, stop)
                        if v < 0:
                            return m
                        buffer[r, q] = v
                    if j != stop:
                        return m
            else:
                if size != n:
                    return m
                for q in range(n):
                    state[r, q] = buf[i + q]
            seen |= 1 << number
            i += size
        if seen != 0b11111100:
            return m
        ticks[r] = tick
    return -1


def encode_robot_states(tick: int, x, y, theta, battery, buffer, state) -> bytes:
    """One RobotStates message on its own, by the writer's kernel (for tests and tools)."""
    n = len(state)
    buf = np.empty(MESSAGE_HEADER + 64 + 20 * n, np.uint8)
    idx = np.empty((1, 3), np.int64)
    end = _put_robot_states(buf, 0, idx, 0, 1, 0, tick, *(np.ascontiguousarray(a, np.float32)
                            for a in (x, y, theta, battery)),
                            np.ascontiguousarray(buffer, np.uint16),
                            np.ascontiguousarray(state, np.uint8))
    return buf[MESSAGE_HEADER:end].tobytes()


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
        self._room(4, 4 * MESSAGE_HEADER + 64 + 20 * len(state) + len(fsm) + len(messages)
                   + len(events))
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
            self._out.write(struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 6 + 16 * len(rows),
                                        int(ch), 16 * len(rows)))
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
class Messages:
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
    messages: dict[int, Messages] = field(default_factory=dict)  # by channel id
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
        self.rows = np.empty((size // 9 + 1, 5), np.int64)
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
    `bulk` maps topics to decoders (`reserve(total_bytes)`, `add(chunk, rows)`) that take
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
            if pos + 9 > size:
                raise EOFError("inside a record (killed while recording?)")
            op, length = struct.unpack_from("<BQ", data, pos)
            if length > size - pos - 9:
                raise EOFError("inside a record (killed while recording?)")
            content = view[pos + 9:pos + 9 + length]
            pos += 9 + length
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
                chunks.append(Chunk(compression="", data=bytes(view[pos - 9 - length:pos]),
                                    message_start_time=0, message_end_time=0,
                                    uncompressed_crc=0, uncompressed_size=9 + length))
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
        decoder.reserve(sum(c.uncompressed_size for c in chunks))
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
        for op, start, length in rows[rows[:, 0] != _MESSAGE][:, :3].tolist():
            if op in (Opcode.SCHEMA, Opcode.CHANNEL):
                _definition(out, op, memoryview(buf)[start:start + length])
    for ch, lo, hi in zip(chans.tolist(), bounds[:-1].tolist(), bounds[1:].tolist(),
                          strict=True):
        part = msgs[lo:hi]
        c = out.channels.get(ch)
        decoder = bulk.get(c.topic) if c is not None else None
        out.messages.setdefault(ch, Messages()).add(buf, part, keep=decoder is None)
        if decoder is not None:
            decoder.add(buf, part)


_MESSAGE = int(Opcode.MESSAGE)


class RobotRows:
    """Bulk decoder of the RobotStates channel into (ticks, robots) arrays: x, y, theta,
    battery (float32), buffer (uint16), state (uint8), and the ticks. Messages not in
    swarmlog's own layout go through `slow(bytes)` (the protobuf library), so any valid
    encoding decodes; a message that cannot be decoded stops it and is kept as `error`."""

    def __init__(self, slow):
        self.slow = slow
        self.n: int | None = None
        self.t = 0
        self.error = ""
        self._bytes = 0

    def reserve(self, total_bytes: int) -> None:
        self._bytes = total_bytes

    def _allocate(self, n: int) -> None:
        # an upper bound on the messages the chunks can hold; pages never touched cost nothing
        cap = self._bytes // (MESSAGE_HEADER + 16 * n + 6) + 1
        self.n = n
        self.floats = np.empty((4, cap, n), np.float32)
        self.buffer = np.empty((cap, n), np.uint16)
        self.state = np.empty((cap, n), np.uint8)
        self.ticks = np.empty(cap, np.int64)

    def add(self, buf: np.ndarray, rows: np.ndarray) -> None:
        """Decode one chunk's messages (rows of start, length, log time) into the arrays."""
        if self.error:
            return
        try:
            if self.n is None:
                s, length = int(rows[0, 0]), int(rows[0, 1])
                self._allocate(len(self.slow(buf[s:s + length].tobytes())[1]))
            if self.t + len(rows) > len(self.ticks):
                raise ValueError("more robot-state messages than the chunks can hold")
            self._decode(buf, rows, self.t)
            self.t += len(rows)
        except Exception as e:  # noqa: BLE001 - reported when the arrays are asked for
            self.error = f"{type(e).__name__}: {e}"

    def _decode(self, buf, rows, row0) -> None:
        done = 0
        while done < len(rows):
            bad = _decode_robot_rows(buf, rows[done:], self.n, self.floats, self.buffer,
                                     self.state, self.ticks, row0 + done)
            if bad < 0:
                return
            m = done + bad
            r = row0 + m
            s, length = int(rows[m, 0]), int(rows[m, 1])
            tick, x, y, th, b, bu, st = self.slow(buf[s:s + length].tobytes())
            self.ticks[r] = tick
            self.floats[0, r], self.floats[1, r], self.floats[2, r], self.floats[3, r] = x, y, th, b
            self.buffer[r], self.state[r] = bu, st
            done = m + 1

    def arrays(self, n: int) -> dict[str, np.ndarray]:
        if self.error:
            raise ValueError(self.error)
        if self.n is None:
            self._allocate(n)
        if self.n != n:
            raise ValueError(f"the messages hold {self.n} robots, the config says {n}")
        t = self.t
        return {"x": self.floats[0, :t], "y": self.floats[1, :t], "theta": self.floats[2, :t],
                "battery": self.floats[3, :t], "buffer": self.buffer[:t],
                "state": self.state[:t], "tick": self.ticks[:t]}
