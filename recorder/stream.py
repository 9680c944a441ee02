"""Reading a big MCAP file in bounded memory: an index of its records, then one chunk at a time.

`index_file` walks the top-level records without loading chunk data (it reads each record's
length and seeks past it): header, schemas, channels, metadata and footer are parsed as the
in-memory walk parses them (recorder/walk.py) and chunks are noted by where their data lies.
Message indexes are not read: what a file holds is counted from its chunks themselves
(`iter_chunks`), as the in-memory walk does, so an index that lies changes nothing.
`iter_chunks` reads, checks and splits the chunks one by one, so a pass over a file holds one
chunk (256 KiB uncompressed, as swarmlog writes them) and what the caller keeps of it.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import BinaryIO

import numpy as np
from mcap.opcode import Opcode
from mcap.records import Chunk, Footer

from swarmlog.recorder.layout import CHUNK_HEAD, MAGIC, MESSAGE_HEADER, RECORD_PREFIX
from swarmlog.recorder.walk import (
    McapDamage,
    Opener,
    Refused,
    Scan,
    file_chunk,
    file_record,
    parse_record,
)

SMALL_RECORD = 64 * 1024 * 1024  # a non-chunk record larger than this is not swarmlog's: refused


@dataclass
class ChunkRef:
    """Where one chunk's compressed data lies in the file, and what its record says of it."""

    data_offset: int
    data_length: int
    compression: str
    uncompressed_size: int
    crc: int
    t0: int
    t1: int


@dataclass
class Index:
    scan: Scan  # header, schemas, channels, metadata, footer, problem (no messages)
    chunks: list[ChunkRef] = field(default_factory=list)
    counts: dict[int, list[int]] = field(default_factory=dict)  # channel: count, first, last ns

    def count(self, groups: dict[int, np.ndarray]) -> None:
        """Add one opened chunk's messages (rows of start, length, log time by channel)."""
        for ch, rows in groups.items():
            t = rows[:, 2]
            c = self.counts.setdefault(ch, [0, int(t.min()), int(t.max())])
            c[0] += len(t)
            c[1], c[2] = min(c[1], int(t.min())), max(c[2], int(t.max()))


def _read(f: BinaryIO, n: int) -> bytes:
    b = f.read(n)
    if len(b) != n:
        raise EOFError("inside a record (killed while recording?)")
    return b


def _chunk_ref(f: BinaryIO, start: int, length: int) -> ChunkRef:
    head = _read(f, CHUNK_HEAD.size)
    t0, t1, size, crc, n = CHUNK_HEAD.unpack(head)
    compression = _read(f, n).decode()
    (data_length,) = struct.unpack("<Q", _read(f, 8))
    data_offset = start + RECORD_PREFIX + CHUNK_HEAD.size + n + 8
    if data_offset + data_length > start + RECORD_PREFIX + length:
        raise McapDamage("a chunk record is shorter than its data length says")
    return ChunkRef(data_offset, data_length, compression, size, crc, t0, t1)


def index_file(f: BinaryIO, size: int, check_header=None, check_chunk=None) -> Index:
    """The file's records but its chunks' contents. Raises McapDamage only for the magic;
    later damage is reported in `Index.scan.problem` (everything before it is kept)."""
    f.seek(0)
    if f.read(len(MAGIC)) != MAGIC:
        raise McapDamage("not an MCAP file (bad magic bytes)")
    index = Index(Scan())
    try:
        _walk(f, size, index, check_header, check_chunk)
    except Refused:
        raise
    except EOFError as e:
        index.scan.problem = f"cut short {e}: read up to the last whole chunk"
    except McapDamage as e:
        index.scan.problem = f"damaged ({e}): read up to the damage"
    except Exception as e:  # noqa: BLE001 - a damaged record must never become a traceback
        index.scan.problem = f"damaged ({type(e).__name__}: {e}): read up to the damage"
    return index


def _walk(f: BinaryIO, size: int, index: Index, check_header, check_chunk) -> None:
    out = index.scan
    pos = len(MAGIC)
    while pos < size:
        f.seek(pos)
        op, length = struct.unpack("<BQ", _read(f, RECORD_PREFIX))
        if length > size - pos - RECORD_PREFIX:
            raise EOFError("inside a record (killed while recording?)")
        if op == Opcode.CHUNK:
            ref = _chunk_ref(f, pos, length)
            if check_chunk is not None:
                check_chunk(SimpleNamespace(uncompressed_size=ref.uncompressed_size,
                                            data=range(ref.data_length)))
            index.chunks.append(ref)
        elif op in (Opcode.HEADER, Opcode.SCHEMA, Opcode.CHANNEL, Opcode.METADATA,
                    Opcode.MESSAGE_INDEX, Opcode.FOOTER, Opcode.MESSAGE):
            if length > SMALL_RECORD:
                raise McapDamage(f"a record of {length:,} bytes outside any chunk")
            content = memoryview(_read(f, length))
            if file_record(out, op, content, check_header) or op == Opcode.MESSAGE_INDEX:
                pass  # (message indexes: the chunks are counted instead)
            elif op == Opcode.MESSAGE:  # a message outside any chunk: a chunk of its own
                index.chunks.append(ChunkRef(-pos, RECORD_PREFIX + length, "", RECORD_PREFIX + length,
                                             0, 0, 0))
            else:
                parse_record(Footer, content)
                f.seek(pos + RECORD_PREFIX + length)
                if f.read(len(MAGIC)) != MAGIC:
                    raise EOFError("after the footer, before the closing magic")
                out.footer = True
                return
        pos += RECORD_PREFIX + length


def iter_chunks(f: BinaryIO, index: Index) -> Iterator[tuple[np.ndarray, dict[int, np.ndarray], str]]:
    """Each chunk in file order, opened: (its bytes, its message rows by channel id, problem).
    Channel definitions found inside a chunk are added to `index.scan` before its messages are
    handed out. The bytes are a reused buffer: use them before asking for the next chunk. The
    first damage ends the iteration (its problem is the last item's)."""
    opener = Opener([SimpleNamespace(uncompressed_size=c.uncompressed_size) for c in index.chunks])
    for ref in index.chunks:
        if ref.data_offset < 0:  # a bare message record, read whole
            f.seek(-ref.data_offset)
            data = f.read(ref.data_length)
        else:
            f.seek(ref.data_offset)
            data = f.read(ref.data_length)
        chunk = Chunk(compression=ref.compression, data=data, message_start_time=ref.t0,
                      message_end_time=ref.t1, uncompressed_crc=ref.crc,
                      uncompressed_size=ref.uncompressed_size)
        if len(data) != ref.data_length:
            yield opener.buf[:0], {}, "a chunk is cut short"
            return
        buf, rows, problem = opener.open(chunk)
        msgs, chans, bounds = file_chunk(buf, rows, index.scan, opener.compiled)
        groups = {ch: msgs[lo:hi] for ch, lo, hi in
                  zip(chans.tolist(), bounds[:-1].tolist(), bounds[1:].tolist(), strict=True)}
        yield buf, groups, problem
        if problem:
            return


__all__ = ["ChunkRef", "Index", "MESSAGE_HEADER", "index_file", "iter_chunks"]
