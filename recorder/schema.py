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

SCHEMA_VERSION = 2  # 2: /config names the controller; /world's vocabulary says what each state means
PROFILE = "swarmlog"
PACKAGE = "swarmlog"

_T = descriptor_pb2.FieldDescriptorProto
_REP = _T.LABEL_REPEATED
_OPT = _T.LABEL_OPTIONAL


@dataclass(frozen=True)
class Field:
    name: str
    type: int  # protobuf field type
    repeated: bool
    column: str = ""  # how readers decode it: a dtype (i32, i64, str) or a vocabulary key


# message name -> its fields, numbered from 1 in this order. Every per-tick message has a scalar
# `tick`; the table channels (fsm, messages, events) hold one row per element of their
# repeated fields, which readers decode by `column` (recorder/reader.py `decode_table`).
_MESSAGES: dict[str, tuple[Field, ...]] = {
    "RobotStates": (  # every tick, all robots; arrays indexed by robot id (recorder/wire.py)
        Field("tick", _T.TYPE_UINT32, False),
        Field("x", _T.TYPE_FLOAT, True),
        Field("y", _T.TYPE_FLOAT, True),
        Field("theta", _T.TYPE_FLOAT, True),
        Field("battery", _T.TYPE_FLOAT, True),
        Field("buffer", _T.TYPE_UINT32, True),
        Field("state", _T.TYPE_BYTES, False),  # one byte per robot: index into the state names
    ),
    "FsmTransitions": (  # on change: the transitions of one tick
        Field("tick", _T.TYPE_UINT32, False),
        Field("robot", _T.TYPE_UINT32, True, "i32"),
        Field("src", _T.TYPE_UINT32, True, "states"),
        Field("dst", _T.TYPE_UINT32, True, "states"),
        Field("cause", _T.TYPE_STRING, True, "str"),
    ),
    "Messages": (  # sends and deliveries of one tick
        Field("tick", _T.TYPE_UINT32, False),
        Field("id", _T.TYPE_UINT64, True, "i64"),
        Field("type", _T.TYPE_UINT32, True, "message_types"),
        Field("sender", _T.TYPE_INT32, True, "i32"),
        Field("addressee", _T.TYPE_INT32, True, "i32"),  # -1: broadcast
        Field("receiver", _T.TYPE_INT32, True, "i32"),  # -1: the send itself
        Field("hop", _T.TYPE_UINT32, True, "i32"),
        Field("status", _T.TYPE_UINT32, True, "message_status"),
        Field("sent_tick", _T.TYPE_UINT32, True, "i64"),
        Field("payload", _T.TYPE_STRING, True, "str"),  # JSON object
    ),
    "Events": (  # the events of one tick
        Field("tick", _T.TYPE_UINT32, False),
        Field("kind", _T.TYPE_STRING, True, "str"),
        Field("robot", _T.TYPE_INT32, True, "i32"),  # -1: not about one robot
        Field("data", _T.TYPE_STRING, True, "str"),  # JSON object
    ),
}


def field_number(message: str, name: str) -> int:
    return next(k for k, f in enumerate(_MESSAGES[message], start=1) if f.name == name)


def columns(message: str) -> tuple[Field, ...]:
    """The repeated fields of a table message, in order: one column each (plus `tick`)."""
    return tuple(f for f in _MESSAGES[message] if f.repeated)


def _file_descriptor(name: str = "swarmlog.proto", package: str = PACKAGE,
                     keep=lambda fields: fields) -> descriptor_pb2.FileDescriptorProto:
    """The messages of _MESSAGES as a protobuf file, each with the fields `keep` keeps of its
    own (numbered by their place in _MESSAGES whatever is left out)."""
    fd = descriptor_pb2.FileDescriptorProto(name=name, package=package, syntax="proto3")
    for message, fields in _MESSAGES.items():
        m = fd.message_type.add(name=message)
        kept = keep(fields)
        for num, f in enumerate(fields, start=1):
            if f in kept:
                m.field.add(name=f.name, number=num, type=f.type, label=_REP if f.repeated else _OPT)
    return fd


_FD = _file_descriptor()
_POOL = descriptor_pool.DescriptorPool()
_POOL.Add(_FD)
CLASSES = {name: message_factory.GetMessageClass(_POOL.FindMessageTypeByName(f"{PACKAGE}.{name}"))
           for name in _MESSAGES}


def _tick_and_first_column(fields: tuple[Field, ...]) -> tuple[Field, ...]:
    """A table message's `tick` and first column alone: what a reader needs to give every row
    its tick without decoding the rest (recorder/decode.py)."""
    first = next(f for f in fields if f.repeated)
    return tuple(f for f in fields if f.name == "tick" or f is first)


_ROWS_POOL = descriptor_pool.DescriptorPool()  # apart from _POOL: not in the files' schema data
_ROWS_POOL.Add(_file_descriptor("swarmlog_rows.proto", f"{PACKAGE}.rows", _tick_and_first_column))
ROW_CLASSES = {name: message_factory.GetMessageClass(
    _ROWS_POOL.FindMessageTypeByName(f"{PACKAGE}.rows.{name}")) for name in _MESSAGES}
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
class ChannelSpec:
    """One channel of the recording: topic, schema and encodings."""

    topic: str
    schema_name: str
    schema_encoding: str  # "protobuf" or "jsonschema"
    message_encoding: str  # "protobuf" or "json"

    @property
    def message(self) -> str:
        """The protobuf message name (RobotStates, ...) of a protobuf channel."""
        return self.schema_name.removeprefix(f"{PACKAGE}.")

    def schema_data(self) -> bytes:
        if self.schema_encoding == "protobuf":
            return descriptor_set()
        js = WORLD_JSONSCHEMA if self.topic == WORLD.topic else CONFIG_JSONSCHEMA
        return json.dumps(js, sort_keys=True).encode()


CONFIG = ChannelSpec("/config", "swarmlog.Config", "jsonschema", "json")
WORLD = ChannelSpec("/world", "swarmlog.World", "jsonschema", "json")
ROBOTS = ChannelSpec("/robots/state", "swarmlog.RobotStates", "protobuf", "protobuf")
ROBOT_ARRAYS = ("x", "y", "theta", "battery", "buffer", "state")  # per robot, every tick
FSM = ChannelSpec("/fsm", "swarmlog.FsmTransitions", "protobuf", "protobuf")
MESSAGES = ChannelSpec("/messages", "swarmlog.Messages", "protobuf", "protobuf")
EVENTS = ChannelSpec("/events", "swarmlog.Events", "protobuf", "protobuf")
CHANNELS = (CONFIG, WORLD, ROBOTS, FSM, MESSAGES, EVENTS)

# What a schema-1 recording's states meant (it did not say: only the thesis's controller wrote
# schema 1): the task each state's time counts as, and the role the replay shows. A schema-2
# recording carries its controller's own in /world's vocabulary.
V1_MEANING = {
    "dispatch": ("idle", "gatherer"), "explore": ("gatherer", "gatherer"),
    "sense": ("gatherer", "gatherer"), "recruit": ("exchange", "gatherer"),
    "exchange": ("exchange", "gatherer"), "available": ("idle", "idle"),
    "to_exchange": ("relayer", "relayer"), "relay": ("relayer", "relayer"),
    "deposit": ("deposition", "gatherer"), "recharge": ("recharge", "recharge"),
    "terminate": ("terminate", "done"), "dead": ("dead", "dead"),
    "patrol": ("energy", "energy robot"), "serve": ("energy", "energy robot"),
    "give_energy": ("energy", "energy robot"), "refill": ("energy", "energy robot"),
    "wait_energy": ("recharge", "waits for energy"),
}

V1_FLAGS = {"recharge": ["recharging"], "refill": ["recharging"]}  # what the tools read of them

META_RUN = "swarmlog"  # metadata record written at the start: config, seed, versions
META_END = "swarmlog.end"  # metadata record written when the run is finished: outcome
DISK_FULL = "disk_full"  # the end record's outcome of a recording its disk filled up under
