"""Encoding and decoding of the per-tick channels.

The robot-state message is the hot path (once per tick, every robot), so it is encoded here
straight into protobuf's standard wire format (proto3, packed repeated fields) from numpy
arrays; a test checks the bytes equal what the protobuf library serialises. Everything else
goes through the protobuf library.
"""

from __future__ import annotations

import json
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from swarmlog.recorder.schema import Events, FsmTransitions, Messages, RobotStates

if TYPE_CHECKING:  # the recorder observes sim output; reading never needs sim/
    from swarmlog.sim.types import TickOutput


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


_small_varint = lru_cache(maxsize=8192)(_varint)  # tags and lengths repeat every tick


def _len_field(number: int, payload: bytes) -> bytes:
    if not payload:
        return b""
    return _small_varint((number << 3) | 2) + _small_varint(len(payload)) + payload


def _packed_uint32(a: np.ndarray) -> bytes:
    a = np.asarray(a, dtype=np.uint32)
    if not len(a):
        return b""
    if int(a.max()) < 0x80:
        return a.astype(np.uint8).tobytes()
    return b"".join(_varint(int(v)) for v in a)


def encode_robot_states(out: TickOutput) -> bytes:
    parts = [b"\x08" + _varint(out.tick) if out.tick else b""]  # tick: field 1, varint
    for number, arr in ((2, out.x), (3, out.y), (4, out.theta), (5, out.battery)):
        parts.append(_len_field(number, np.ascontiguousarray(arr, dtype="<f4").tobytes()))
    parts.append(_len_field(6, _packed_uint32(out.buffer)))
    parts.append(_len_field(7, np.ascontiguousarray(out.state, dtype=np.uint8).tobytes()))
    return b"".join(parts)


def _json(pairs) -> str:
    return json.dumps(dict(pairs), sort_keys=True, separators=(",", ":"))


def encode_transitions(out: TickOutput) -> bytes:
    tr = out.transitions
    return FsmTransitions(tick=out.tick, robot=[t.robot for t in tr], src=[int(t.src) for t in tr],
                          dst=[int(t.dst) for t in tr], cause=[t.cause for t in tr]
                          ).SerializeToString(deterministic=True)


def encode_messages(out: TickOutput) -> bytes:
    ms = out.messages
    return Messages(
        tick=out.tick, id=[r.msg.id for r in ms], type=[int(r.msg.type) for r in ms],
        sender=[r.msg.sender for r in ms], addressee=[r.msg.addressee for r in ms],
        receiver=[r.receiver for r in ms], hop=[r.hop for r in ms], status=[r.status for r in ms],
        sent_tick=[r.msg.tick for r in ms], payload=[_json(r.msg.payload) for r in ms],
    ).SerializeToString(deterministic=True)


def encode_events(out: TickOutput) -> bytes:
    return encode_event_list(out.tick, out.events)


def encode_event_list(tick: int, ev) -> bytes:
    return Events(tick=tick, kind=[e.kind for e in ev], robot=[e.robot for e in ev],
                  data=[_json(e.data) for e in ev]).SerializeToString(deterministic=True)


def _read_varint(data: bytes, i: int) -> tuple[int, int]:
    shift = result = 0
    while True:
        b = data[i]
        i += 1
        result |= (b & 0x7F) << shift
        if not b & 0x80:
            return result, i
        shift += 7


def decode_robot_states_lib(data: bytes):
    """Reference decode through the protobuf library."""
    m = RobotStates.FromString(data)
    return (m.tick, np.array(m.x, np.float32), np.array(m.y, np.float32),
            np.array(m.theta, np.float32), np.array(m.battery, np.float32),
            np.array(m.buffer, np.uint16), np.frombuffer(m.state, np.uint8))


_FLOATS = {2: 1, 3: 2, 4: 3, 5: 4}
_EMPTY_F = np.zeros(0, np.float32)


def decode_robot_states(data: bytes, n: int | None = None):
    """Fast decode of the robot-state wire format (np.frombuffer on the packed fields).

    Falls back to the protobuf library for anything it does not expect (unpacked floats,
    multi-byte buffer varints, unknown fields), so any valid encoding decodes.
    """
    out: list = [0, _EMPTY_F, _EMPTY_F, _EMPTY_F, _EMPTY_F, np.zeros(0, np.uint16), np.zeros(0, np.uint8)]
    i, end = 0, len(data)
    mv = memoryview(data)
    while i < end:
        key, i = _read_varint(data, i)
        field, wire = key >> 3, key & 7
        if field == 1 and wire == 0:
            out[0], i = _read_varint(data, i)
            continue
        if wire != 2:
            return decode_robot_states_lib(data)
        length, i = _read_varint(data, i)
        chunk = mv[i:i + length]
        i += length
        if field in _FLOATS:
            out[_FLOATS[field]] = np.frombuffer(chunk, "<f4")
        elif field == 6:
            b = np.frombuffer(chunk, np.uint8)
            if b.size and b.max() >= 0x80:
                return decode_robot_states_lib(data)
            out[5] = b.astype(np.uint16)
        elif field == 7:
            out[6] = np.frombuffer(chunk, np.uint8)
        else:
            return decode_robot_states_lib(data)
    return tuple(out)
