"""Live streaming while recording: the recorder's per-tick output, drawn as replay draws it.

The observer takes each tick's output with the messages the MCAP writer encoded for it, decodes
a batch of ticks' events and messages with the reader's own channel decoders, and hands the
batch to the replay Drawer: the viewer sees the entities `swarmlog replay` would produce from the
finished file, through one code path. It never touches the simulation: the recording is byte-identical with or without it.
"""

from __future__ import annotations

import time

import numpy as np
import rerun as rr

from swarmlog.recorder.reader import decode_table
from swarmlog.recorder.schema import EVENTS, MESSAGES, ROBOT_ARRAYS
from swarmlog.recorder.writer import RecordingWriter
from swarmlog.replay.entities import Batch, Drawer, ReplayOptions, blueprint
from swarmlog.replay.sink import open_stream


class LiveObserver:
    """An observer of a recording run: call with each tick's output, `close()` at the end.

    It reads the world message and each tick's encoded fsm / messages / events payloads from
    the MCAP writer it watches (`source`, observing the run before it), so nothing is encoded
    twice. A batch goes out when it holds at least `every` ticks and enough wall time has
    passed since the last one: `interval`, or four times what drawing the last batch took,
    whichever is longer. Each batch costs a few `send_columns` calls per robot whatever its
    length, so this bounds the drawing to about a fifth of the wall time at any swarm size; a
    run paced to real time gets a batch every `interval` seconds (small lag)."""

    def __init__(self, stream: rr.RecordingStream, source: RecordingWriter, every: int = 10,
                 opts: ReplayOptions | None = None, interval: float = 0.5):
        self.stream = stream
        self.source = source
        self.vocab = source.world["vocabulary"]
        self.every = max(1, every)
        self.interval = interval
        self._gap = interval
        self._last_flush = time.perf_counter()
        self.drawer = Drawer(stream, source.world, self.vocab, source.cfg.run.dt,
                             opts or ReplayOptions(), source.cfg.robots.count)
        self._robots: list = []  # the ticks' outputs since the last batch
        self._events: list[bytes] = []
        self._messages: list[bytes] = []

    def __call__(self, out) -> None:
        """One tick, after the writer wrote it."""
        enc = self.source.last_encoded
        self._robots.append(out)
        if out.events:
            self._events.append(enc[EVENTS.topic])
        if out.messages:
            self._messages.append(enc[MESSAGES.topic])
        if len(self._robots) >= self.every and time.perf_counter() - self._last_flush >= self._gap:
            self.flush()

    def flush(self) -> None:
        if not self._robots:
            return
        t0 = time.perf_counter()
        # robot arrays straight from the outputs: exactly what the writer encodes (the round-trip
        # test proves it); events and messages through the reader's decoders, as replay sees them
        ticks = np.array([o.tick for o in self._robots], np.int64)
        n = len(self._robots)  # one concatenate per array: np.stack costs ~1 us per tick
        arrays = {k: np.concatenate([getattr(o, k) for o in self._robots]).reshape(n, -1)
                  for k in ROBOT_ARRAYS}
        self.drawer.send(Batch(ticks, arrays, decode_table(EVENTS, self._events, self.vocab),
                               decode_table(MESSAGES, self._messages, self.vocab)))
        self._robots, self._events, self._messages = [], [], []
        self._last_flush = time.perf_counter()
        self._gap = max(self.interval, 4 * (self._last_flush - t0))

    def close(self, outcome: str = "", last_tick: int = -1) -> None:
        self.flush()
        self.stream.flush()


def live_stream(recording_id: str, save=None, serve: bool = False, connect: str | None = None,
                memory: bool = False, on_serving=None, side: float | None = None) -> rr.RecordingStream:
    """A Rerun stream for live viewing (see replay.sink.open_stream)."""
    from swarmlog import SwarmlogError
    try:
        return open_stream(recording_id, blueprint(side=side), save=save, serve=serve, connect=connect,
                           memory=memory, on_serving=on_serving)
    except SwarmlogError as e:
        raise SwarmlogError(f"--live: {e}") from None
