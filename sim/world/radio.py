"""Range-limited broadcast with multi-hop gossip: one hop per tick, dedup by id, hop limit, loss;
and persistent broadcasts that stay in the swarm, as Buzz's virtual stigmergy keeps them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarmlog.sim.kernels import search
from swarmlog.sim.world.messages import DELIVERED, DROPPED, SENT, Message, MessageRecord


@dataclass
class _InFlight:
    msg: Message
    frontier: np.ndarray  # robots that broadcast it this tick
    seen: np.ndarray  # bool (N,): robots that already hold it
    hop: int
    until: int = -1  # persistent until this tick (-1: an ordinary message)
    hops: np.ndarray | None = None  # persistent: the hop at which each holder got it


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
    nobody forwards it further (copies would reach nobody who uses them). A persistent
    message (`send(..., until=tick)`) spreads the same way, and besides every robot holding it
    (below the hop limit) offers it again every `period` ticks to the neighbours that do not
    hold it yet, so robots that come into range later still get it, until that tick or until
    its sender retires it; an addressed one is carried so until its addressee has it (store and
    forward through the moving swarm). Each delivery over one link is dropped with probability
    `loss`, drawn from the radio's own random stream.
    """

    def __init__(self, n: int, comm_range: float, hop_limit: int, loss: float,
                 rng: np.random.Generator, side: float, period: int = 1):
        self.n = n
        self.side = side
        self.range = comm_range
        self.hop_limit = hop_limit
        self.loss = loss
        self.rng = rng
        self.period = max(1, period)
        self.active: list[_InFlight] = []
        self.next_id = 0
        self._wanted = np.zeros(n, dtype=bool)
        self._best = np.full(n, -1, np.int64)  # persist_spread's scratch
        self._reached = np.empty(n, np.int64)

    def send(self, type_: int, sender: int, addressee: int, tick: int, payload: tuple,
             transmit: bool = True, until: int = -1) -> MessageRecord:
        msg = Message(self.next_id, type_, sender, addressee, tick, payload)
        self.next_id += 1
        if not transmit:
            return MessageRecord(msg, -1, 0, DROPPED)
        seen = np.zeros(self.n, dtype=bool)
        seen[sender] = True
        hops = None
        if until >= 0:
            hops = np.zeros(self.n, np.int64)
        self.active.append(_InFlight(msg, np.array([sender], dtype=np.int64), seen, 0, until, hops))
        return MessageRecord(msg, -1, 0, SENT)

    def retire(self, sender: int, type_: int) -> None:
        """Stop spreading the persistent broadcasts of this type from this sender."""
        self.active = [f for f in self.active
                       if not (f.until >= 0 and f.msg.sender == sender and f.msg.type == type_)]

    def _links(self, src: np.ndarray, dst: np.ndarray):
        """Which receivers got it over at least one surviving link, and which lost every link."""
        if self.loss > 0 and len(dst):
            survived = self.rng.random(len(dst)) >= self.loss
            got = np.unique(dst[survived])
            missed = np.setdiff1d(np.unique(dst[~survived]), got, assume_unique=True)
            return got, missed, src[survived], dst[survived]
        return np.unique(dst), dst[:0], src, dst

    def step(self, pos: np.ndarray, can_hear: np.ndarray, tick: int = 0):
        """Advance every message one hop. Returns (inbox deliveries, log records)."""
        deliveries: list[tuple[int, Message]] = []
        records: list[MessageRecord] = []
        self.active = [f for f in self.active if f.until < 0 or tick <= f.until]
        full = tick % self.period == 0  # every holder offers its persistent messages again
        senders, anyone = self._senders(full)
        if not anyone:
            return deliveries, records  # nothing can move this tick: no neighbourhoods needed
        indptr, indices = search.radio_rows(pos, self.range, self.side, senders)
        still: list[_InFlight] = []
        for f in self.active:
            if f.until >= 0:
                keep = (not full and not len(f.frontier)  # nobody new to offer it this tick
                        or self._persist(f, indptr, indices, can_hear, deliveries, records, full))
            else:
                keep = self._hop(f, indptr, indices, can_hear, deliveries, records)
            if keep:
                still.append(f)
        self.active = still
        return deliveries, records

    def _senders(self, full: bool) -> tuple[np.ndarray, bool]:
        """Who transmits this tick (the only rows of the adjacency the hops read): each
        message's frontier, and every holder of a persistent one when `full` (its sender is
        always one; an ordinary message in flight always has a frontier); and whether anyone
        does."""
        w = self._wanted
        w[:] = False
        anyone = False
        for f in self.active:
            if full and f.until >= 0:
                np.logical_or(w, f.seen, out=w)
                anyone = True
            elif len(f.frontier):  # (a persistent message often has nobody new to offer it)
                w[f.frontier] = True
                anyone = True
        return w, anyone

    def _hop(self, f: _InFlight, indptr, indices, can_hear, deliveries, records) -> bool:
        src, dst = _gather(indptr, indices, f.frontier)
        ok = can_hear[dst] & ~f.seen[dst]
        hop = f.hop + 1
        got, missed, _, _ = self._links(src[ok], dst[ok])
        f.seen[got] = True
        m = f.msg
        if m.addressee < 0:
            for r in got.tolist():
                deliveries.append((r, m))
                records.append(MessageRecord(m, r, hop, DELIVERED))
            records.extend(MessageRecord(m, r, hop, DROPPED) for r in missed.tolist())
        else:
            if m.addressee in got:
                deliveries.append((m.addressee, m))
                records.append(MessageRecord(m, m.addressee, hop, DELIVERED))
                return False  # consumed
            if m.addressee in missed:
                records.append(MessageRecord(m, m.addressee, hop, DROPPED))
        if hop < self.hop_limit and len(got):
            f.frontier, f.hop = got, hop
            return True
        return False

    def _persist(self, f: _InFlight, indptr, indices, can_hear, deliveries, records,
                 full: bool) -> bool:
        """The robots that got it last tick (every holder, when `full`) offer it to the
        neighbours that lack it, below the hop limit (step() calls it only when someone
        does: every holder when `full`, else a frontier)."""
        if self.loss == 0:  # the common case, in one compiled pass (every holder offers it when full)
            got = search.persist_spread(indptr, indices, f.frontier, full, f.seen, f.hops, can_hear,
                                         self.hop_limit, self._best, self._reached)
            missed = got[:0]
        else:
            offer = np.flatnonzero(f.seen) if full else f.frontier
            holders = offer[can_hear[offer] & (f.hops[offer] < self.hop_limit)]
            src, dst = _gather(indptr, indices, holders)
            ok = can_hear[dst] & ~f.seen[dst]
            got, missed, s_ok, d_ok = self._links(src[ok], dst[ok])
            if len(got):
                best = np.full(self.n, np.iinfo(np.int64).max)
                np.minimum.at(best, d_ok, f.hops[s_ok] + 1)
                f.hops[got] = best[got]
                f.seen[got] = True
        f.frontier = got
        m = f.msg
        if m.addressee >= 0:  # carried by whoever holds it until its addressee has it
            if f.seen[m.addressee]:
                deliveries.append((m.addressee, m))
                records.append(MessageRecord(m, m.addressee, int(f.hops[m.addressee]), DELIVERED))
                return False  # consumed
            if len(missed) and m.addressee in missed:
                records.append(MessageRecord(m, m.addressee, 0, DROPPED))
            return True
        for r in got.tolist():
            deliveries.append((r, m))
            records.append(MessageRecord(m, r, int(f.hops[r]), DELIVERED))
        # a newcomer that missed it is offered it again next tick
        records.extend(MessageRecord(m, r, 0, DROPPED) for r in missed.tolist())
        return True
