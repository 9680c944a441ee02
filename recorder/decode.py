"""Decoding a recording's channels into arrays and frames: the table channels (fsm, messages,
events) through their schema's field list, the robot states through recorder/wire.py's bulk
decoder, a run's consecutive ticks as a Batch."""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from swarmlog.recorder import codec
from swarmlog.recorder.layout import MESSAGE_HEADER
from swarmlog.recorder.schema import CLASSES, ROW_CLASSES, ChannelSpec, columns

if TYPE_CHECKING:  # polars and the compiled decoder load when a table is first decoded
    import polars as pl

    from swarmlog.recorder import wire


def decode_table(channel: ChannelSpec, raw: list[bytes], vocabulary: dict) -> pl.DataFrame:
    """The messages of a table channel (fsm, messages, events) as one frame: a `tick` column
    and one column per repeated field of its schema, decoded as the schema's field list says
    (integer codes named through the recording's vocabulary).

    Protobuf parses concatenated messages as one whose repeated fields are the messages'
    fields in order, so the columns come from one parse of all the messages joined; each
    message's tick and row count from a parse of it as `ROW_CLASSES` declares it (its tick and
    first column alone: the same numbers and types). That holds only when every message parses
    on its own: otherwise (a damaged payload; invalid text, which only the full parse checks)
    the messages are decoded one by one, which raises what a damaged message raises. Both give
    the same frame (tests/test_recorder.py); the joined parse takes some 40% of the time
    (a thesis-grid recording's three tables: 4.3 -> 1.6 ms)."""
    fields = columns(channel.message)
    first = fields[0].name
    try:
        rows = ROW_CLASSES[channel.message]
        heads = [rows.FromString(data) for data in raw]
        joined = CLASSES[channel.message].FromString(b"".join(raw))
    except Exception:  # noqa: BLE001 - a message that does not parse alone: decoded one by one
        return decode_table_one_by_one(channel, raw, vocabulary)
    ticks = np.repeat(np.array([h.tick for h in heads], np.int64),
                      np.array([len(getattr(h, first)) for h in heads], np.int64))
    return _table(fields, ticks, {f.name: getattr(joined, f.name) for f in fields}, vocabulary)


def decode_table_one_by_one(channel: ChannelSpec, raw: list[bytes], vocabulary: dict) -> pl.DataFrame:
    """decode_table, message by message: the reference, and the path for damaged messages."""
    fields = columns(channel.message)
    cls = CLASSES[channel.message]
    ticks: list[int] = []
    cols: dict[str, list] = {f.name: [] for f in fields}
    first = fields[0].name
    for data in raw:
        m = cls.FromString(data)
        ticks += [m.tick] * len(getattr(m, first))
        for name, values in cols.items():
            values += getattr(m, name)
    return _table(fields, ticks, cols, vocabulary)


def _table(fields, ticks, cols: dict, vocabulary: dict) -> pl.DataFrame:
    import polars as pl
    dtypes = {"i32": pl.Int32, "i64": pl.Int64, "str": pl.String}
    out = {"tick": pl.Series(ticks, dtype=pl.Int64)}
    for f in fields:
        if f.column in dtypes:
            out[f.name] = pl.Series(list(cols[f.name]), dtype=dtypes[f.column])
        else:
            names = vocabulary[f.column]
            out[f.name] = pl.Series([names[v] for v in cols[f.name]], dtype=pl.String)
    return pl.DataFrame(out)


def event_rows(events: pl.DataFrame, kind: str) -> list[tuple[int, int, dict]]:
    """(tick, robot, data) of the events of one kind, data parsed from its JSON. Series masks:
    eager and a few us each, where a DataFrame filter goes through polars' lazy engine."""
    m = events["kind"] == kind
    return [(t, r, json.loads(d)) for t, r, d in
            zip(events["tick"].filter(m).to_list(), events["robot"].filter(m).to_list(),
                events["data"].filter(m).to_list(), strict=True)]


@dataclass
class Batch:
    """Consecutive ticks of a run: the unit metrics and the replay drawer take."""

    ticks: np.ndarray
    arrays: dict  # x, y, theta, battery, buffer, state: (ticks, robots)
    events: pl.DataFrame
    messages: pl.DataFrame


def robot_rows(segments=()) -> wire.RobotRows:
    """The bulk decoder of the robot states (recorder/wire.py), fed the (chunk, rows) segments
    given: none for a reader that feeds it chunk by chunk itself."""
    from swarmlog.recorder import wire
    robots = wire.RobotRows(codec.decode_robot_states_lib)
    if segments:
        robots.reserve(sum(int(r[:, 1].sum()) + len(r) * MESSAGE_HEADER for _, r in segments),
                       MESSAGE_HEADER)
        for buf, r in segments:
            robots.add(buf, r)
    return robots


def decode_robots(buf: np.ndarray, rows: np.ndarray, n: int) -> dict[str, np.ndarray]:
    a = robot_rows([(buf, rows)]).arrays(n)
    return {k: v.copy() for k, v in a.items()}  # its arrays are sized for the chunk, not a view


def concat_arrays(parts: list[dict], n: int) -> dict[str, np.ndarray]:
    dtypes = {"x": np.float32, "y": np.float32, "theta": np.float32, "battery": np.float32,
              "buffer": np.uint16, "state": np.uint8}
    out = {k: (np.concatenate([p[k] for p in parts]) if parts else np.zeros((0, n), d))
           for k, d in dtypes.items()}
    out["tick"] = np.concatenate([p["tick"] for p in parts]) if parts else np.zeros(0, np.int64)
    return out
