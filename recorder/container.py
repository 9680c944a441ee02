"""The MCAP container in bulk, on top of the mcap library's record classes: the layout shared by
writer and reader (opcodes, record sizes) and the chunked writer.

The mcap library writes and reads a file one Python call per record. For swarmlog's per-tick
channels that is the bottleneck: in the recording loop at N=20 the library's add_message took
about 11 us a tick, a fifth of a simulation step, and on reading, its per-record parsing was
two thirds of the decode time (measured, see docs/decisions.md). So the per-message records
are handled in bulk: message records are appended to the open chunk by numba kernels (here)
and chunks are split back into messages by one kernel pass (recorder/walk.py); message indexes
are built from arrays. Every other record (header, schema, channel, metadata, chunk, chunk
index, statistics, summary offsets, data end, footer) is serialised and parsed by
`mcap.records`. The robot-state payload itself is recorder/wire.py's.

Files written here are checked by the mcap library's own reader (with CRCs) and by Foxglove's
TypeScript indexed reader in the test suite; the reader reads files written by the mcap
library too (older swarmlog recordings, other tools' files for the error path).
"""

from __future__ import annotations

import struct
from typing import BinaryIO

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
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

from swarmlog.numba_setup import bind, njit
from swarmlog.recorder.layout import (
    INDEX_ENTRY,
    MAGIC,
    MESSAGE_FIXED,
    MESSAGE_HEADER,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    TICK_MESSAGES,
    crc32,
)
from swarmlog.recorder.wire import max_payload, put_robot_states


# -- kernels: message records in a chunk buffer ---------------------------------------------
@njit(cache=True, inline="always")
def _u64(buf, pos, v):
    for b in range(8):
        buf[pos + b] = (v >> (8 * b)) & 0xFF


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


@njit(cache=True, aot="(u1[::1], i8, i8[:, ::1], i8, i8, i8, bytes) -> (i8, i8)")
def _put_extra(buf, pos, idx, n, channel, log_time, data):
    """A message record holding `data` (bytes) unless it is empty; returns (pos, n)."""
    if len(data) == 0:
        return pos, n
    _message_header(buf, pos, idx, n, channel, log_time, len(data))
    p = pos + MESSAGE_HEADER
    for k in range(len(data)):
        buf[p + k] = data[k]
    return p + len(data), n + 1


@njit(cache=True, aot=(
    "(u1[::1], i8, i8[:, ::1], i8, i8[::1], i8, i8, f4[::1], f4[::1], f4[::1], f4[::1], "
    "u2[::1], u1[::1], bytes, bytes, bytes) -> (i8, i8)"))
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
        self._k_tick = self._k_extra = None  # (numba_setup.bind: the buffers keep their types)
        self._out.write(MAGIC)
        self._record(Header(profile, library))
        self.safe_end = 0  # file offset after the last chunk (and its indexes) fully written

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
        a = (self._buf, self._pos, self._idx, self._n, channel, log_time, data)
        self._pos, self._n = (self._k_extra or bind(self, "_k_extra", _put_extra, a))(*a)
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
        a = (self._buf, self._pos, self._idx, self._n, channels, log_time, tick, x, y, theta,
             battery, buffer, state, fsm, messages, events)
        self._pos, self._n = (self._k_tick or bind(self, "_k_tick", _put_tick, a))(*a)
        if self._pos > self._chunk_size:
            self._finish_chunk()

    def _finish_chunk(self) -> None:
        if not self._n:
            return
        idx = self._idx[:self._n]
        data = self._buf[:self._pos].tobytes()
        times = idx[:, 1]
        t0, t1 = int(times.min()), int(times.max())
        counts = np.bincount(idx[:, 0], minlength=len(self._counts))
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
        entry = ChunkIndex(
            message_start_time=t0, message_end_time=t1, chunk_start_offset=start,
            chunk_length=length, message_index_offsets=index_offsets,
            message_index_length=self._out.tell() - index_start, compression="zstd",
            compressed_size=len(compressed), uncompressed_size=len(data))
        self._out.flush()  # a finished chunk reaches the OS at once: a SIGKILL keeps it
        # only a chunk the OS has taken counts (a full disk fails the flush before this line)
        self._chunk_indexes.append(entry)
        self._counts += counts
        self._pos = self._n = 0
        self.safe_end = self._out.tell()

    def flush(self) -> None:
        """End the chunk in progress (if any) and hand everything to the OS."""
        self._finish_chunk()
        self._out.flush()
        self.safe_end = self._out.tell()

    def written(self, channel: int) -> int:
        """Messages of a channel in the chunks written so far (not the one in progress)."""
        return int(self._counts[channel])

    def resume_at_safe_end(self, stream: BinaryIO) -> None:
        """Go on in `stream`, positioned at `safe_end` (the file cut back there): the chunk in
        progress and whatever of a failed write reached the file are dropped."""
        self._out = stream
        self._pos = self._n = 0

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
