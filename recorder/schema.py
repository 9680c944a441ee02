"""The log schema, defined once: channels, their protobuf / JSON schemas, and the vocabulary.

The names behind the integer codes (states, message types, delivery status) travel in the
file, in the world message's `vocabulary`: readers take them from there, never from sim/.
Per-tick channels are protobuf (package `swarmlog`), columnar: one message per tick holding
arrays, as the MCAP protobuf convention wants it (schema = a FileDescriptorSet). The rare
channels (config, world) are JSON with a jsonschema. Writer, reader, replay and metrics all
import from here.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

SCHEMA_VERSION = 1
PROFILE = "swarmlog"
PACKAGE = "swarmlog"

_T = descriptor_pb2.FieldDescriptorProto
_REP = _T.LABEL_REPEATED
_OPT = _T.LABEL_OPTIONAL

# message name -> [(field name, type, repeated, comment)]
_MESSAGES: dict[str, list[tuple[str, int, bool]]] = {
    "RobotStates": [  # every tick, all robots; arrays indexed by robot id
        ("tick", _T.TYPE_UINT32, False),
        ("x", _T.TYPE_FLOAT, True),
        ("y", _T.TYPE_FLOAT, True),
        ("theta", _T.TYPE_FLOAT, True),
        ("battery", _T.TYPE_FLOAT, True),
        ("buffer", _T.TYPE_UINT32, True),
        ("state", _T.TYPE_BYTES, False),  # one byte per robot: index into the state names
    ],
    "FsmTransitions": [  # on change: the transitions of one tick
        ("tick", _T.TYPE_UINT32, False),
        ("robot", _T.TYPE_UINT32, True),
        ("src", _T.TYPE_UINT32, True),
        ("dst", _T.TYPE_UINT32, True),
        ("cause", _T.TYPE_STRING, True),
    ],
    "Messages": [  # sends and deliveries of one tick
        ("tick", _T.TYPE_UINT32, False),
        ("id", _T.TYPE_UINT64, True),
        ("type", _T.TYPE_UINT32, True),
        ("sender", _T.TYPE_INT32, True),
        ("addressee", _T.TYPE_INT32, True),  # -1: broadcast
        ("receiver", _T.TYPE_INT32, True),  # -1: the send itself
        ("hop", _T.TYPE_UINT32, True),
        ("status", _T.TYPE_UINT32, True),  # index into the status names
        ("sent_tick", _T.TYPE_UINT32, True),
        ("payload", _T.TYPE_STRING, True),  # JSON object
    ],
    "Events": [  # the events of one tick
        ("tick", _T.TYPE_UINT32, False),
        ("kind", _T.TYPE_STRING, True),
        ("robot", _T.TYPE_INT32, True),  # -1: not about one robot
        ("data", _T.TYPE_STRING, True),  # JSON object
    ],
}


def _file_descriptor() -> descriptor_pb2.FileDescriptorProto:
    fd = descriptor_pb2.FileDescriptorProto(name="swarmlog.proto", package=PACKAGE, syntax="proto3")
    for name, fields in _MESSAGES.items():
        m = fd.message_type.add(name=name)
        for num, (fname, ftype, rep) in enumerate(fields, start=1):
            m.field.add(name=fname, number=num, type=ftype, label=_REP if rep else _OPT)
    return fd


_FD = _file_descriptor()
_POOL = descriptor_pool.DescriptorPool()
_POOL.Add(_FD)
CLASSES = {name: message_factory.GetMessageClass(_POOL.FindMessageTypeByName(f"{PACKAGE}.{name}"))
           for name in _MESSAGES}
RobotStates = CLASSES["RobotStates"]
FsmTransitions = CLASSES["FsmTransitions"]
Messages = CLASSES["Messages"]
Events = CLASSES["Events"]


def descriptor_set() -> bytes:
    """The FileDescriptorSet that is the MCAP schema data of every protobuf channel."""
    return descriptor_pb2.FileDescriptorSet(file=[_FD]).SerializeToString(deterministic=True)


WORLD_JSONSCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "swarmlog world",
    "type": "object",
    "required": ["side", "cell", "grid", "sinks", "docks", "exchange_points", "blobs",
                 "slots", "vocabulary"],
    "properties": {
        "side": {"type": "number"}, "cell": {"type": "number"}, "grid": {"type": "integer"},
        "robot_radius": {"type": "number"},
        "sinks": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
        "docks": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
        "exchange_points": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
        "slots": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
        "blobs": {"type": "array", "items": {"type": "object", "properties": {
            "cell": {"type": "integer"}, "x": {"type": "number"}, "y": {"type": "number"},
            "colour": {"type": "string"}}}},
        "vocabulary": {"type": "object"},
    },
}

CONFIG_JSONSCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "swarmlog config",
    "type": "object",
    "required": ["swarmlog_version", "schema_version", "seed", "config_hash", "config", "derived"],
    "properties": {
        "swarmlog_version": {"type": "string"}, "schema_version": {"type": "integer"},
        "seed": {"type": "integer"}, "config_hash": {"type": "string"},
        "config": {"type": "object"}, "derived": {"type": "object"},
    },
}


@dataclass(frozen=True)
class Channel:
    topic: str
    schema_name: str
    schema_encoding: str  # "protobuf" or "jsonschema"
    message_encoding: str  # "protobuf" or "json"

    def schema_data(self) -> bytes:
        if self.schema_encoding == "protobuf":
            return descriptor_set()
        js = WORLD_JSONSCHEMA if self.topic == WORLD.topic else CONFIG_JSONSCHEMA
        return json.dumps(js, sort_keys=True).encode()


CONFIG = Channel("/config", "swarmlog.Config", "jsonschema", "json")
WORLD = Channel("/world", "swarmlog.World", "jsonschema", "json")
ROBOTS = Channel("/robots/state", "swarmlog.RobotStates", "protobuf", "protobuf")
ROBOT_ARRAYS = ("x", "y", "theta", "battery", "buffer", "state")  # per robot, every tick
FSM = Channel("/fsm", "swarmlog.FsmTransitions", "protobuf", "protobuf")
MESSAGES = Channel("/messages", "swarmlog.Messages", "protobuf", "protobuf")
EVENTS = Channel("/events", "swarmlog.Events", "protobuf", "protobuf")
CHANNELS = (CONFIG, WORLD, ROBOTS, FSM, MESSAGES, EVENTS)

META_RUN = "swarmlog"  # metadata record written at the start: config, seed, versions
META_END = "swarmlog.end"  # metadata record written when the run is finished: outcome
TICK_NS = 100_000_000  # default dt; the actual dt is in the config (log_time = tick * dt)
