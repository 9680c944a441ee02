"""The RobotStates wire codec: swarmlog's per-tick message in protobuf's wire format, in bulk.

One RobotStates message a tick holds every robot (schema.py): tick (field 1, varint), x, y,
theta, battery (2-5, packed float32), buffer (6, packed varint) and state (7, bytes, one per
robot). The writer encodes it straight from the simulator's arrays and the reader decodes
whole chunks of them straight into (ticks, robots) arrays, with numba kernels; the bytes are
the protobuf library's deterministic serialisation (a test checks it), and any message not in
this exact layout (other field order, unknown fields, long varints) is decoded by the protobuf
library instead (`RobotRows.slow`). Nothing here knows about MCAP records (recorder/container.py).
"""

from __future__ import annotations

import numpy as np

from swarmlog.numba_setup import njit

# field numbers of swarmlog.RobotStates (recorder/schema.py; a test checks they agree). The
# kernels index x..battery by number, so the four float fields are 2..5
F_TICK, F_X, F_Y, F_THETA, F_BATTERY, F_BUFFER, F_STATE = 1, 2, 3, 4, 5, 6, 7
WIRE_VARINT, WIRE_LEN = 0, 2
ALL_FIELDS = sum(1 << f for f in (F_X, F_Y, F_THETA, F_BATTERY, F_BUFFER, F_STATE))  # seen-mask
VARINT_2 = 0x4000  # buffer counts below this take at most 2 varint bytes (a uint16 at most 3)


def max_payload(n: int) -> int:
    """Upper bound of one message's bytes for n robots: 16 n floats, up to 3 bytes a buffer
    count, 1 a state, and 64 for the tick, tags and lengths."""
    return 20 * n + 64


def min_payload(n: int) -> int:
    """Lower bound of one message's bytes for n robots (to bound the messages a file holds)."""
    return 16 * n + 6


@njit(cache=True, inline="always")
def _varint(buf, pos, v):
    while v >= 0x80:
        buf[pos] = (v & 0x7F) | 0x80
        v >>= 7
        pos += 1
    buf[pos] = v
    return pos + 1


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


@njit(cache=True)
def _packed_bytes(buf, pos, number, data):
    """A length-delimited field holding `data` (omitted when empty, as proto3 does)."""
    if data.size == 0:
        return pos
    buf[pos] = (number << 3) | WIRE_LEN
    pos = _varint(buf, pos + 1, data.size)
    buf[pos:pos + data.size] = data
    return pos + data.size


@njit(cache=True)
def put_robot_states(buf, p, tick, x, y, theta, battery, buffer, state):
    """One RobotStates message into buf at p; returns its end. x, y, theta, battery are
    float32, buffer uint16, state uint8 (contiguous)."""
    if tick:
        buf[p] = (F_TICK << 3) | WIRE_VARINT
        p = _varint(buf, p + 1, tick)
    p = _packed_bytes(buf, p, F_X, x.view(np.uint8))
    p = _packed_bytes(buf, p, F_Y, y.view(np.uint8))
    p = _packed_bytes(buf, p, F_THETA, theta.view(np.uint8))
    p = _packed_bytes(buf, p, F_BATTERY, battery.view(np.uint8))
    if buffer.size:
        length = 0
        for v in buffer:
            length += 1 if v < 0x80 else (2 if v < VARINT_2 else 3)
        buf[p] = (F_BUFFER << 3) | WIRE_LEN
        p = _varint(buf, p + 1, length)
        for v in buffer:
            p = _varint(buf, p, v)
    return _packed_bytes(buf, p, F_STATE, state)


def encode_robot_states(tick: int, x, y, theta, battery, buffer, state) -> bytes:
    """One RobotStates message on its own, by the writer's kernel (for tests and tools)."""
    buf = np.empty(max_payload(len(state)), np.uint8)
    end = put_robot_states(buf, 0, tick, *(np.ascontiguousarray(a, np.float32)
                                           for a in (x, y, theta, battery)),
                           np.ascontiguousarray(buffer, np.uint16),
                           np.ascontiguousarray(state, np.uint8))
    return buf[:end].tobytes()


@njit(cache=True, inline="always")
def _read_buffer(buf, i, size, n, out, r):
    """Field 6 into out[r]: one byte per robot when every count is below 128, else varints.
    Returns False when it is not n counts."""
    if size == n:
        for q in range(n):
            if buf[i + q] >= 0x80:
                return False
            out[r, q] = buf[i + q]
        return True
    j, stop = i, i + size
    for q in range(n):
        v, j = _read_varint(buf, j, stop)
        if v < 0:
            return False
        out[r, q] = v
    return j == stop


@njit(cache=True, nogil=True, aot=(
    "(u1[::1], i8[:, ::1], i8, f4[:, :, ::1], u2[:, ::1], u1[:, ::1], i8[::1], i8) -> i8"))
def _decode_rows(buf, rows, n, floats, buffer, state, ticks, row0):
    """Decode RobotStates messages (rows of content start, length) straight into rows
    row0.. of the output arrays; `floats` is (4, T, N) float32 (x, y, theta, battery).
    Returns -1 when all decoded, else the index of the first message not in the expected
    shape (the caller decodes that one the slow way)."""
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
            if number == F_TICK and wire == WIRE_VARINT:
                tick, i = _read_varint(buf, i, end)
                if tick < 0:
                    return m
                continue
            if wire != WIRE_LEN or number < F_X or number > F_STATE:
                return m
            size, i = _read_varint(buf, i, end)
            if size < 0 or size > end - i:
                return m
            if number <= F_BATTERY:
                if size != 4 * n:
                    return m
                floats[number - F_X, r, :] = buf[i:i + size].view(np.float32)
            elif number == F_BUFFER:
                if not _read_buffer(buf, i, size, n, buffer, r):
                    return m
            else:
                if size != n:
                    return m
                for q in range(n):
                    state[r, q] = buf[i + q]
            seen |= 1 << number
            i += size
        if seen != ALL_FIELDS:
            return m
        ticks[r] = tick
    return -1


class RobotRows:
    """Bulk decoder of the RobotStates channel into (ticks, robots) arrays: x, y, theta,
    battery (float32), buffer (uint16), state (uint8), and the ticks. Messages not in
    swarmlog's own layout go through `slow(bytes)` (the protobuf library), so any valid
    encoding decodes; a message that cannot be decoded stops it and is kept as `error`.

    The container hands it the channel's messages chunk by chunk (`add`), after `reserve`
    told it how many bytes all chunks hold and the bytes each record adds to a payload."""

    def __init__(self, slow):
        self.slow = slow
        self.n: int | None = None
        self.t = 0
        self.error = ""
        self._bytes = 0
        self._overhead = 0

    def reserve(self, total_bytes: int, record_overhead: int) -> None:
        self._bytes, self._overhead = total_bytes, record_overhead

    def _allocate(self, n: int) -> None:
        # an upper bound on the messages the chunks can hold; pages never touched cost nothing
        cap = self._bytes // (self._overhead + min_payload(n)) + 1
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
            bad = _decode_rows(buf, rows[done:], self.n, self.floats, self.buffer, self.state,
                               self.ticks, row0 + done)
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
