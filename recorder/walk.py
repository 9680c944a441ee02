"""Reading the MCAP container in bulk: one pass over a file in memory, chunk by chunk.

Top-level records are walked in order and parsed by `mcap.records` (the chunk record by hand,
so its data stays a view into the file); message indexes are skipped (every chunk is read in
order). Each chunk is decompressed into one reused buffer, CRC-checked and split into records
by one kernel pass; the messages of channels with a bulk decoder (the robot states,
recorder/wire.py) are decoded while the chunk is in cache, other channels' payloads are copied
out compactly. The first damage stops the walk: everything before it is kept.
"""

from __future__ import annotations

import struct
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from io import BytesIO

import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Footer, Header, Metadata, Schema

from swarmlog.recorder.layout import (
    CHUNK_HEAD,
    MAGIC,
    MESSAGE_FIXED,
    MESSAGE_HEADER,
    OP_MESSAGE,
    OVER_BUDGET,
    RECORD_PREFIX,
    crc32,
)

MAX_CHUNK_RECORDS = 200_000  # a swarmlog chunk (256 KiB) holds at most ~8,500 records


# -- kernels: a chunk's records ---------------------------------------------------------------
# In plain Python and numpy here; the compiled twins (recorder/walk_jit.py) take over for files
# whose chunks hold more than JIT_BYTES, or in a process that has them at hand: numba loaded
# already, or the kernels compiled ahead of time (swarmlog/aot.py, which load without numba).
# Both give the same rows (tests/test_hardening.py reads the corpus of bad files through both).
JIT_BYTES = 32 << 20
COMPILED: bool | None = None  # None: by size and by what is loaded; True / False: always (tests)


def use_compiled(big: bool) -> bool:
    if COMPILED is not None:
        return COMPILED
    from swarmlog import aot
    return big or "numba" in sys.modules or aot.loaded() is not None


_RECORD = struct.Struct("<BQ")  # opcode, content length
_CHANNEL = struct.Struct("<H")
_LOG_TIME = struct.Struct("<q")  # read as int64, as the compiled kernel reads it
_LENGTH_LIMIT = 1 << 63  # a length the compiled kernel reads as negative


def _split_chunk(buf: np.ndarray, out: np.ndarray) -> int:
    """walk_jit.split_chunk in Python: rows of opcode, content start, length (messages: past
    their header, with channel and log time); the row count, -1 - rows where a record overruns
    the chunk, OVER_BUDGET past `out`'s rows."""
    i, end, cap = 0, buf.size, out.shape[0]
    rows: list[tuple[int, int, int, int, int]] = []
    code = None
    while i < end:
        if len(rows) >= cap:
            code = OVER_BUDGET
            break
        if i + RECORD_PREFIX > end:
            code = -1 - len(rows)
            break
        op, length = _RECORD.unpack_from(buf, i)
        if length >= _LENGTH_LIMIT or length > end - i - RECORD_PREFIX:
            code = -1 - len(rows)
            break
        if op == OP_MESSAGE:
            if length < MESSAGE_FIXED:
                code = -1 - len(rows)
                break
            rows.append((op, i + MESSAGE_HEADER, length - MESSAGE_FIXED,
                         _CHANNEL.unpack_from(buf, i + 9)[0], _LOG_TIME.unpack_from(buf, i + 15)[0]))
        else:
            rows.append((op, i + RECORD_PREFIX, length, 0, 0))
        i += RECORD_PREFIX + length
    if rows:
        got = np.array(rows, dtype=np.int64)
        out[:len(rows), :3] = got[:, :3]
        msg = got[:, 0] == OP_MESSAGE
        out[:len(rows), 3:][msg] = got[msg, 3:]
    return len(rows) if code is None else code


def group_messages(rows: np.ndarray, compiled: bool):
    """The message rows of a split chunk grouped by channel, file order kept within each:
    (rows of content start, length, log time; channel ids ascending; group bounds; the count
    of other records)."""
    if compiled:
        from swarmlog.recorder.walk_jit import group_messages as kernel
        return kernel(np.ascontiguousarray(rows))
    msg = rows[rows[:, 0] == OP_MESSAGE]
    by = msg[np.argsort(msg[:, 3], kind="stable")]
    chans, counts = np.unique(by[:, 3], return_counts=True)
    bounds = np.zeros(len(chans) + 1, np.int64)
    np.cumsum(counts, out=bounds[1:])
    return (np.ascontiguousarray(by[:, [1, 2, 4]]), chans.astype(np.int64), bounds,
            len(rows) - len(msg))


def file_chunk(buf: np.ndarray, rows: np.ndarray, out: Scan, compiled: bool):
    """One opened chunk: its schemas and channels filed into `out` (the first with an id
    wins), its messages grouped by channel: (rows, channel ids, group bounds)."""
    msgs, chans, bounds, others = group_messages(rows, compiled)
    if others:
        for op, start, length in rows[rows[:, 0] != OP_MESSAGE][:, :3].tolist():
            if op in (Opcode.SCHEMA, Opcode.CHANNEL):
                definition(out, op, memoryview(buf)[start:start + length])
    return msgs, chans, bounds


def _gather(buf: np.ndarray, rows: np.ndarray, compiled: bool):
    """Copy the payloads (rows of start, length) out of a chunk into one compact buffer;
    returns it and the rows in it."""
    if compiled:
        from swarmlog.recorder.walk_jit import gather as kernel
        return kernel(buf, np.ascontiguousarray(rows))
    n = rows[:, 1]
    at = np.zeros(len(rows), np.int64)
    np.cumsum(n[:-1], out=at[1:])
    idx = np.repeat(rows[:, 0] - at, n) + np.arange(int(n.sum()), dtype=np.int64)
    return buf[idx], np.stack([at, n.astype(np.int64)], axis=1)


# -- the walk -------------------------------------------------------------------------------
class McapDamage(Exception):
    """The file stops being readable here; everything before it is kept."""


class Refused(Exception):
    """Raised by a scan's `check_chunk` (or a chunk over the records budget) to refuse the
    whole file."""


class TooLarge(Exception):  # noqa: N818 - a signal to the caller, not an error
    """The chunks of a file held in memory would decode to more than the caller's budget."""


@dataclass
class MessageSegments:
    """The messages of one channel: log times, and (unless a bulk decoder took them) their
    payloads, per chunk as a compact buffer and rows of (start, length)."""

    times: list[np.ndarray] = field(default_factory=list)
    segments: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)

    def add(self, buf: np.ndarray, rows: np.ndarray, keep: bool, compiled: bool) -> None:
        """rows: (content start, content length, log time) in `buf`, a chunk."""
        self.times.append(rows[:, 2])
        if keep:
            self.segments.append(_gather(buf, rows, compiled))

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


def parse_record(cls, content: memoryview, *extra):
    return cls.read(ReadDataStream(BytesIO(content)), *extra)


def file_record(out: Scan, op: int, content: memoryview, check_header=None) -> bool:
    """File a header, schema, channel or metadata record into `out` (the header checked by
    `check_header`); False for any other record."""
    if op == Opcode.HEADER:
        out.header = parse_record(Header, content)
        if check_header is not None:
            check_header(out.header)
    elif op in (Opcode.SCHEMA, Opcode.CHANNEL):
        definition(out, op, content)
    elif op == Opcode.METADATA:
        m = parse_record(Metadata, content)
        out.metadata[m.name] = dict(m.metadata)
    else:
        return False
    return True


def definition(out: Scan, op: int, content: memoryview) -> None:
    """File a schema or channel record (in the data section or inside a chunk); the first
    one with an id wins."""
    if op == Opcode.SCHEMA:
        sch = parse_record(Schema, content)
        out.schemas.setdefault(sch.id, sch)
    else:
        c = parse_record(Channel, content)
        out.channels.setdefault(c.id, c)


class Opener:
    """Decompresses, checks and splits chunks into one reused buffer: it stays in cache and
    costs no fresh pages. What a chunk yields must be used before the next one is opened."""

    def __init__(self, chunks: list[Chunk]):
        size = max((c.uncompressed_size for c in chunks), default=0)
        self.buf = np.empty(size, np.uint8)
        # rows for every record a chunk of that size could hold, up to the records budget
        self.rows = np.empty((min(size // RECORD_PREFIX + 1, MAX_CHUNK_RECORDS + 1), 5), np.int64)
        self.zstd = zstandard.ZstdDecompressor()
        # compiled kernels for a big file, or where numba is loaded anyway
        self.compiled = use_compiled(sum(c.uncompressed_size for c in chunks) > JIT_BYTES)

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
        if self.compiled:
            from swarmlog.recorder.walk_jit import split_chunk
            k = split_chunk(buf, self.rows)
        else:
            k = _split_chunk(buf, self.rows)
        if k == OVER_BUDGET:
            raise Refused(f"a chunk holds more than {MAX_CHUNK_RECORDS:,} records (swarmlog "
                          "writes a few thousand a chunk): refused")
        if k < 0:
            return buf, self.rows[:-1 - k], "a record inside a chunk overruns it"
        return buf, self.rows[:k], ""




def _chunk(content: memoryview) -> Chunk:
    """A Chunk record whose data is a view into the file (mcap.records.Chunk.read copies it
    twice; the layout is the same)."""
    t0, t1, size, crc, n = CHUNK_HEAD.unpack_from(content)
    at = CHUNK_HEAD.size
    compression = bytes(content[at:at + n]).decode()
    (length,) = struct.unpack_from("<Q", content, at + n)
    data = content[at + n + 8:at + n + 8 + length]
    if len(data) != length:
        raise McapDamage("a chunk record is shorter than its data length says")
    return Chunk(compression=compression, data=data, message_start_time=t0,
                 message_end_time=t1, uncompressed_crc=crc, uncompressed_size=size)


def scan(data: bytes, check_chunk=None, bulk: dict | None = None, check_header=None,
         max_total: int | None = None) -> Scan:
    """Read every record of an MCAP file held in memory, in order, until the footer or the
    first damage. `check_header(header)` and `check_chunk(chunk)` may raise Refused: the
    header is checked as soon as it is read, a chunk before it is decompressed. `bulk` maps
    topics to decoders (`reserve(total_bytes, record_overhead)`, `add(chunk, rows)`) that take
    that channel's messages chunk by chunk while the chunk is in cache; other channels'
    payloads are kept in `Scan.messages`. Raises McapDamage only for the magic; later damage
    is reported in `Scan.problem`; TooLarge before any chunk is opened if the chunks claim more
    than `max_total` bytes in all (the caller reads such a file a chunk at a time)."""
    if data[:len(MAGIC)] != MAGIC:
        raise McapDamage("not an MCAP file (bad magic bytes)")
    out = Scan()
    chunks: list[Chunk] = []
    try:
        _walk(data, out, chunks, check_header, check_chunk)
    except Refused:
        raise
    except EOFError as e:
        out.problem = f"cut short {e}: read up to the last whole chunk"
    except McapDamage as e:
        out.problem = f"damaged ({e}): read up to the damage"
    except Exception as e:  # noqa: BLE001 - a damaged record must never become a traceback
        out.problem = f"damaged ({type(e).__name__}: {e}): read up to the damage"
    total = sum(c.uncompressed_size for c in chunks)
    if max_total is not None and total > max_total:
        raise TooLarge(total)
    bulk = bulk or {}
    for decoder in bulk.values():
        decoder.reserve(total, MESSAGE_HEADER)
    opener = Opener(chunks)
    for buf, rows, problem in map(opener.open, chunks):
        try:
            _take(buf, rows, out, bulk, opener.compiled)
        except Exception as e:  # noqa: BLE001 - a damaged record must never become a traceback
            problem = problem or f"a record in a chunk: {type(e).__name__}: {e}"
        if problem:  # the first damage in file order: nothing after it is used
            out.problem, out.footer = f"damaged ({problem}): read up to the damage", False
            break
    return out


def _walk(data: bytes, out: Scan, chunks: list[Chunk], check_header, check_chunk) -> None:
    """The top-level records in order: definitions and metadata into `out`, chunks (not yet
    opened) into `chunks`, until the footer. Raises EOFError where the file is cut short."""
    view = memoryview(data)
    size, pos = len(data), len(MAGIC)
    while pos < size:
        if pos + RECORD_PREFIX > size:
            raise EOFError("inside a record (killed while recording?)")
        op, length = struct.unpack_from("<BQ", data, pos)
        if length > size - pos - RECORD_PREFIX:
            raise EOFError("inside a record (killed while recording?)")
        content = view[pos + RECORD_PREFIX:pos + RECORD_PREFIX + length]
        pos += RECORD_PREFIX + length
        if file_record(out, op, content, check_header):
            continue
        if op == Opcode.CHUNK:
            c = _chunk(content)
            if check_chunk is not None:
                check_chunk(c)
            chunks.append(c)
        elif op == Opcode.MESSAGE:  # a message outside any chunk: a chunk of its own
            chunks.append(Chunk(compression="", data=bytes(view[pos - RECORD_PREFIX - length:pos]),
                                message_start_time=0, message_end_time=0,
                                uncompressed_crc=0, uncompressed_size=RECORD_PREFIX + length))
        elif op == Opcode.FOOTER:
            parse_record(Footer, content)
            if data[pos:pos + len(MAGIC)] != MAGIC:
                raise EOFError("after the footer, before the closing magic")
            out.footer = True
            return
        # message indexes, chunk indexes, statistics, summary offsets, attachments: the
        # reader needs none of them (it reads every chunk in file order)


def _take(buf: np.ndarray, rows: np.ndarray, out: Scan, bulk: dict, compiled: bool) -> None:
    """File the records of one opened chunk: schemas and channels, then messages."""
    msgs, chans, bounds = file_chunk(buf, rows, out, compiled)
    for ch, lo, hi in zip(chans.tolist(), bounds[:-1].tolist(), bounds[1:].tolist(),
                          strict=True):
        part = msgs[lo:hi]
        c = out.channels.get(ch)
        decoder = bulk.get(c.topic) if c is not None else None
        out.messages.setdefault(ch, MessageSegments()).add(buf, part, keep=decoder is None,
                                                           compiled=compiled)
        if decoder is not None:
            decoder.add(buf, part)
