"""Range-limited broadcast with multi-hop gossip: one hop per tick, dedup by id, hop limit, loss."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarmlog.sim.sensing import radio_neighbours
from swarmlog.sim.types import DELIVERED, DROPPED, SENT, Message, MessageRecord, Msg


@dataclass
class _InFlight:
    msg: Message
    frontier: np.ndarray  # robots that rebroadcast it this tick
    seen: np.ndarray  # bool (N,): robots that already hold it
    hop: int


def _gather(indptr: np.ndarray, indices: np.ndarray, nodes: np.ndarray):
    starts, ends = indptr[nodes], indptr[nodes + 1]
    lens = ends - starts
    total = int(lens.sum())
    if total == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    offs = np.cumsum(lens) - lens
    idx = np.repeat(starts - offs, lens) + np.arange(total)
    return np.repeat(nodes, lens), indices[idx]


class Radio:
    """Messages in flight. A sender's neighbours hear it at hop 1 the next tick, and so on.

    Every robot that hears a message for the first time forwards it once (Buzz-style gossip)
    until the hop limit. An addressed message is consumed by its addressee: once it arrives
    nobody forwards it further (copies would reach nobody who uses them). Each delivery over
    one link is dropped with probability `loss`, drawn from the radio's own random stream.
    """

    def __init__(self, n: int, comm_range: float, hop_limit: int, loss: float,
                 rng: np.random.Generator, side: float):
        self.n = n
        self.side = side
        self.range = comm_range
        self.hop_limit = hop_limit
        self.loss = loss
        self.rng = rng
        self.active: list[_InFlight] = []
        self.next_id = 0

    def send(self, type_: Msg, sender: int, addressee: int, tick: int, payload: tuple,
             transmit: bool = True) -> MessageRecord:
        msg = Message(self.next_id, type_, sender, addressee, tick, payload)
        self.next_id += 1
        if not transmit:
            return MessageRecord(msg, -1, 0, DROPPED)
        seen = np.zeros(self.n, dtype=bool)
        seen[sender] = True
        self.active.append(_InFlight(msg, np.array([sender], dtype=np.int64), seen, 0))
        return MessageRecord(msg, -1, 0, SENT)

    def step(self, pos: np.ndarray, can_hear: np.ndarray):
        """Advance every message one hop. Returns (inbox deliveries, log records)."""
        deliveries: list[tuple[int, Message]] = []
        records: list[MessageRecord] = []
        if not self.active:
            return deliveries, records
        indptr, indices = radio_neighbours(pos, self.range, self.side)
        still: list[_InFlight] = []
        for f in self.active:
            src, dst = _gather(indptr, indices, f.frontier)
            ok = can_hear[dst] & ~f.seen[dst]
            src, dst = src[ok], dst[ok]
            hop = f.hop + 1
            if self.loss > 0 and len(dst):
                survived = self.rng.random(len(dst)) >= self.loss
                got = np.unique(dst[survived])
                missed = np.setdiff1d(np.unique(dst[~survived]), got, assume_unique=True)
            else:
                got = np.unique(dst)
                missed = dst[:0]
            f.seen[got] = True
            m = f.msg
            if m.addressee < 0:
                for r in got.tolist():
                    deliveries.append((r, m))
                    records.append(MessageRecord(m, r, hop, DELIVERED))
                records.extend(MessageRecord(m, r, hop, DROPPED) for r in missed.tolist())
                frontier = got
            else:
                if f.seen[m.addressee] and m.addressee in got:
                    deliveries.append((m.addressee, m))
                    records.append(MessageRecord(m, m.addressee, hop, DELIVERED))
                    continue  # consumed
                if m.addressee in missed:
                    records.append(MessageRecord(m, m.addressee, hop, DROPPED))
                frontier = got
            if hop < self.hop_limit and len(frontier):
                f.frontier, f.hop = frontier, hop
                still.append(f)
        self.active = still
        return deliveries, records
