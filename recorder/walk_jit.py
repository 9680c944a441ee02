"""The compiled kernels of recorder/walk.py, for big files (and any process that has numba
loaded already): a chunk's records split in one pass, messages grouped by channel, payloads
gathered. walk.py holds the same three in plain Python and numpy, the same answers to the row,
for a small file read by a process that has no other use for numba."""

from __future__ import annotations

import numpy as np

from swarmlog.numba_setup import njit
from swarmlog.recorder.layout import (
    MESSAGE_FIXED,
    MESSAGE_HEADER,
    OP_MESSAGE,
    OVER_BUDGET,
    RECORD_PREFIX,
)


@njit(cache=True, inline="always")
def _u64_at(buf, pos):
    v = np.int64(0)
    for b in range(8):
        v |= np.int64(buf[pos + b]) << (8 * b)
    return v


@njit(cache=True, nogil=True, aot="(u1[::1], i8[:, ::1]) -> i8")
def split_chunk(buf, out):
    """Walk the records of an uncompressed chunk. Rows of `out`: opcode, start of the
    record's content, its length; for messages also channel and log time, and the content
    start moved past the message header. Returns the row count, -1 - rows if a record
    overruns the chunk, or OVER_BUDGET if the chunk holds more records than `out` has rows."""
    i, k, end = 0, 0, buf.size
    while i < end:
        if k >= out.shape[0]:
            return OVER_BUDGET
        if i + RECORD_PREFIX > end:
            return -1 - k
        length = _u64_at(buf, i + 1)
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
            out[k, 4] = _u64_at(buf, i + 15)
            out[k, 1] = i + MESSAGE_HEADER
            out[k, 2] = length - MESSAGE_FIXED
        k += 1
        i += RECORD_PREFIX + length
    return k


@njit(cache=True, nogil=True, aot="(i8[:, ::1]) -> (i8[:, ::1], i8[::1], i8[::1], i8)")
def group_messages(rows):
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


@njit(cache=True, nogil=True, aot="(u1[::1], i8[:, ::1]) -> (u1[::1], i8[:, ::1])")
def gather(buf, rows):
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
