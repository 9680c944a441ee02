"""Encoding and decoding of the per-tick channels through the protobuf library.

The robot-state message is the hot path (once per tick, every robot): it is encoded and
decoded in bulk by the kernels in recorder/wire.py, straight into and out of protobuf's
standard wire format (proto3, packed repeated fields); tests check those bytes against this
module's protobuf-library path.
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

import numpy as np

from swarmlog.recorder.schema import Events, FsmTransitions, Messages, RobotStates

if TYPE_CHECKING:  # the recorder observes sim output; reading never needs sim/
    from swarmlog.sim.core.types import TickOutput


# what json.dumps(obj, sort_keys=True, separators=(",", ":")) builds on every call (its other
# settings the defaults), built once: the same text, at half the cost of a small payload
_ENCODE = json.JSONEncoder(sort_keys=True, separators=(",", ":")).encode


def _json(pairs) -> str:
    return _ENCODE(dict(pairs))


def encode_transitions(out: TickOutput) -> bytes:
    tr = out.transitions
    return FsmTransitions(tick=out.tick, robot=[t.robot for t in tr], src=[int(t.src) for t in tr],
                          dst=[int(t.dst) for t in tr], cause=[t.cause for t in tr]
                          ).SerializeToString(deterministic=True)


def encode_messages(out: TickOutput) -> bytes:
    ms = out.messages
    text: dict[int, str] = {}  # a message's payload, once for all the records of it this tick
    for r in ms:
        if id(r.msg) not in text:
            text[id(r.msg)] = _json(r.msg.payload)
    return Messages(
        tick=out.tick, id=[r.msg.id for r in ms], type=[int(r.msg.type) for r in ms],
        sender=[r.msg.sender for r in ms], addressee=[r.msg.addressee for r in ms],
        receiver=[r.receiver for r in ms], hop=[r.hop for r in ms], status=[r.status for r in ms],
        sent_tick=[r.msg.tick for r in ms], payload=[text[id(r.msg)] for r in ms],
    ).SerializeToString(deterministic=True)


def encode_events(out: TickOutput) -> bytes:
    return encode_event_list(out.tick, out.events)


def encode_event_list(tick: int, ev) -> bytes:
    return Events(tick=tick, kind=[e.kind for e in ev], robot=[e.robot for e in ev],
                  data=[_json(e.data) for e in ev]).SerializeToString(deterministic=True)


def decode_robot_states_lib(data: bytes):
    """Decode one RobotStates message through the protobuf library: the reference, and the
    fallback for any layout the bulk decoder in recorder/wire.py does not expect."""
    m = RobotStates.FromString(data)
    return (m.tick, np.array(m.x, np.float32), np.array(m.y, np.float32),
            np.array(m.theta, np.float32), np.array(m.battery, np.float32),
            np.array(m.buffer, np.uint16), np.frombuffer(m.state, np.uint8))
