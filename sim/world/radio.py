"""Range-limited broadcast with multi-hop gossip: one hop per tick, dedup by id, hop limit, loss;
and persistent broadcasts that stay in the swarm, as Buzz's virtual stigmergy keeps them."""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from swarmlog.numba_setup import bind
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
    slot: int = -1  # persistent: its row of the radio's tables (seen and hops are views of it)


def _gather(indptr: np.ndarray, indices: np.ndarray, nodes: np.ndarray):
    starts, ends = indptr[nodes], indptr[nodes + 1]
    lens = ends - starts
    total = int(lens.sum())
    if total == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    offs = np.cumsum(lens) - lens
    idx = np.repeat(starts - offs, lens) + np.arange(total)
    return np.repeat(nodes, lens), indices[idx]


class _OneAtATime:
    """The radio's step with loss (mixed into Radio): every message one at a time, in the order
    sent, each link drawn from the radio's stream in that order. At loss 0 it gives what the
    compiled pass of Radio._step_exact gives (tests/test_comm.py holds the two together)."""

    def _step_lossy(self, pos: np.ndarray, can_hear: np.ndarray, full: bool, deliveries: list,
                    records: list) -> None:
        """step() with loss: who transmits, their neighbourhoods, then each message's hop."""
        flight = self.active
        w = self._wanted
        w[:] = False
        for f in flight:
            if full and f.until >= 0:
                np.logical_or(w, f.seen, out=w)
            elif len(f.frontier):  # (a persistent message often has nobody new to offer it)
                w[f.frontier] = True
        if not w.any():
            return  # nothing can move this tick: no neighbourhoods needed
        a = (pos, self.range, self.side, w)
        indptr, indices = (self._k_rows or bind(self, "_k_rows", search.radio_rows, a))(*a)
        for f in flight:
            if f.until >= 0:
                if (full or len(f.frontier)) and not self._persist(f, indptr, indices, can_hear,
                                                                   deliveries, records, full):
                    self._leave(f)
            elif not self._hop(f, indptr, indices, can_hear, deliveries, records):
                del self._ordinary[f.msg.id]

    def _persist(self, f: _InFlight, indptr, indices, can_hear, deliveries, records,
                 full: bool) -> bool:
        """One tick of a persistent message, one at a time (with loss; without, _step_exact
        spreads them all at once): the robots that got it last tick (every holder, when `full`)
        offer it to the neighbours that lack it, below the hop limit, each link surviving or not
        (called only when someone does: every holder when `full`, else a frontier)."""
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


class _Rows:
    """The persistent messages' tables, a row each (a message's row is free again once it
    leaves): who holds it and at which hop, its holders in the order they got it (the last
    fresh[s] of them got it last tick), its addressee, whether the row is in use, and the
    message in it. Grown by doubling, the rows in use copied and their messages' views of
    them (seen, hops) renewed."""

    def __init__(self, n: int, rows: int = 8):
        self.n = n
        self.free_rows: list[int] = []  # a stack: the row freed last is taken first
        self.message: list[_InFlight | None] = []
        self._grow(rows)

    def _grow(self, rows: int) -> None:
        n, old = self.n, getattr(self, "seen", None)
        k = 0 if old is None else len(old)
        # (hops below the hop limit, at most 1,000: int16; robot ids: int32; 7 bytes a robot)
        seen, hops = np.zeros((rows, n), bool), np.zeros((rows, n), np.int16)
        hold = np.zeros((rows, n), np.int32)
        hcount, fresh = np.zeros(rows, np.int64), np.zeros(rows, np.int64)
        addressee, live = np.full(rows, -1, np.int64), np.zeros(rows, bool)
        if old is not None:
            seen[:k], hops[:k], hold[:k] = old, self.hops, self.hold
            hcount[:k], fresh[:k] = self.hcount, self.fresh
            addressee[:k], live[:k] = self.addressee, self.live
        self.seen, self.hops, self.hold = seen, hops, hold
        self.hcount, self.fresh, self.addressee, self.live = hcount, fresh, addressee, live
        self.status = np.zeros(rows, np.int64)  # persist_spread's answer, a row each
        self.free_rows[:0] = range(rows - 1, k - 1, -1)  # (the free list holds none of them)
        self.message.extend([None] * (rows - k))
        for f in self.message:
            if f is not None:
                f.seen, f.hops = seen[f.slot], hops[f.slot]

    def take(self, f: _InFlight) -> None:
        """A row for persistent message f, held by its sender alone (at hop 0)."""
        if not self.free_rows:
            self._grow(2 * len(self.seen))
        s = f.slot = self.free_rows.pop()
        sender = f.msg.sender
        self.seen[s] = False
        self.hops[s] = 0
        self.seen[s, sender] = True
        self.hold[s, 0] = sender
        self.hcount[s] = self.fresh[s] = 1
        self.addressee[s] = f.msg.addressee
        self.live[s] = True
        self.message[s] = f
        f.seen, f.hops = self.seen[s], self.hops[s]

    def free(self, s: int) -> None:
        self.live[s] = False
        self.message[s] = None
        self.free_rows.append(s)

    def fresh_holders(self, s: int) -> list[int]:
        """The robots that got row s's message this tick, in id order."""
        end = int(self.hcount[s])
        return self.hold[s, end - int(self.fresh[s]):end].tolist()


class Radio(_OneAtATime):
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
        # without loss the persistent messages spread in one compiled pass a tick (_step_exact);
        # with loss one at a time, each link drawn (the same hops and holders at loss 0)
        self.exact = loss == 0
        self.next_id = 0
        self._ordinary: dict[int, _InFlight] = {}  # by message id, in the order sent
        self._persistent: dict[int, _InFlight] = {}
        self._expiry: list[tuple[int, int]] = []  # heap of (until, message id)
        # (sender, type): the ids of its persistent messages in flight, for retire
        self._by_origin: dict[tuple[int, int], list[int]] = {}
        self._wanted = np.zeros(n, dtype=bool)
        # the kernels' compiled code (_step_lossy's radio_rows, _step_exact's persist_step),
        # bound at their first call (numba_setup.bind): every call passes the tables' arrays
        # (of one dtype and layout, grown or not), the poses of physics.read and scalars of one
        # kind
        self._k_rows = self._k_step = None
        self._indptr = np.zeros(n + 1, np.int64)  # persist_step's neighbourhoods (CSR)
        self._indices = np.empty(search.ROWS_PER_ROBOT * (n + 1), np.int64)
        self._best = np.full(n, -1, np.int64)  # persist_step's scratch
        self._reached = np.empty(n, np.int64)
        self.rows = _Rows(n)

    @property
    def active(self) -> list[_InFlight]:
        """The messages in flight, in the order sent."""
        return sorted([*self._ordinary.values(), *self._persistent.values()], key=_sent_order)

    @property
    def in_flight(self) -> bool:
        return bool(self._ordinary or self._persistent)

    def _leave(self, f: _InFlight) -> None:
        """A persistent message is carried no further (expired, retired or consumed)."""
        m = f.msg
        del self._persistent[m.id]
        self.rows.free(f.slot)
        same = self._by_origin.get((m.sender, m.type))
        if same is not None:  # (retire has taken the whole list out already)
            same.remove(m.id)
            if not same:
                del self._by_origin[(m.sender, m.type)]

    def send(self, type_: int, sender: int, addressee: int, tick: int, payload: tuple,
             transmit: bool = True, until: int = -1) -> MessageRecord:
        msg = Message(self.next_id, type_, sender, addressee, tick, payload)
        self.next_id += 1
        if not transmit:
            return MessageRecord(msg, -1, 0, DROPPED)
        frontier = np.array([sender], dtype=np.int64)
        if until >= 0:
            f = _InFlight(msg, frontier, None, 0, until)
            self.rows.take(f)
            self._persistent[msg.id] = f
            heapq.heappush(self._expiry, (until, msg.id))
            self._by_origin.setdefault((sender, type_), []).append(msg.id)
        else:
            seen = np.zeros(self.n, dtype=bool)
            seen[sender] = True
            self._ordinary[msg.id] = _InFlight(msg, frontier, seen, 0, until)
        return MessageRecord(msg, -1, 0, SENT)

    def retire(self, sender: int, type_: int) -> None:
        """Stop spreading the persistent broadcasts of this type from this sender."""
        for mid in self._by_origin.pop((sender, type_), ()):
            self._leave(self._persistent[mid])

    def step(self, pos: np.ndarray, can_hear: np.ndarray, tick: int = 0):
        """Advance every message one hop. Returns (inbox deliveries, log records)."""
        deliveries: list[tuple[int, Message]] = []
        records: list[MessageRecord] = []
        ex = self._expiry
        while ex and ex[0][0] < tick:  # persistent until a tick now past
            f = self._persistent.get(heapq.heappop(ex)[1])
            if f is not None:
                self._leave(f)
        full = tick % self.period == 0  # every holder offers its persistent messages again
        if self.exact:
            self._step_exact(pos, can_hear, full, deliveries, records)
        else:
            self._step_lossy(pos, can_hear, full, deliveries, records)
        return deliveries, records

    def _step_exact(self, pos: np.ndarray, can_hear: np.ndarray, full: bool, deliveries: list,
                    records: list) -> None:
        """step() without loss: who transmits, their neighbourhoods and the spread of every
        persistent message in one compiled pass (search.persist_step), then the ordinary
        messages hop, and the records of the messages that reached someone are made in the
        order the messages were sent."""
        w = self._wanted  # (all False between ticks: persist_step leaves it so)
        for f in self._ordinary.values():  # an ordinary message in flight always has a frontier
            w[f.frontier] = True
        rows = self.rows
        while True:
            a = (rows.live, full, rows.hold, rows.hcount, rows.fresh, w, bool(self._ordinary),
                 pos, self.range, self.side, self._indptr, self._indices, rows.addressee,
                 rows.seen, rows.hops, can_hear, self.hop_limit, self._best, self._reached,
                 rows.status)
            entries, spread = (self._k_step or bind(self, "_k_step", search.persist_step, a))(*a)
            if entries >= 0:
                break
            self._indices = np.empty(search.ROWS_GROWTH * len(self._indices), np.int64)
        if not spread and not self._ordinary:
            return  # nothing moved this tick
        indptr, indices, status = self._indptr, self._indices[:entries], rows.status
        moved = [rows.message[s] for s in np.flatnonzero(status).tolist()]
        if self._ordinary:
            moved = sorted([*moved, *self._ordinary.values()], key=_sent_order)
        elif len(moved) > 1:
            moved.sort(key=_sent_order)
        for f in moved:
            m = f.msg
            if f.until < 0:
                if not self._hop(f, indptr, indices, can_hear, deliveries, records):
                    del self._ordinary[m.id]
            elif status[f.slot] == 1:  # its addressee holds it: delivered, carried no further
                deliveries.append((m.addressee, m))
                records.append(MessageRecord(m, m.addressee, int(f.hops[m.addressee]), DELIVERED))
                self._leave(f)
            else:  # a broadcast reached the robots that got it this tick, in id order
                hops = f.hops
                for r in rows.fresh_holders(f.slot):
                    deliveries.append((r, m))
                    records.append(MessageRecord(m, r, int(hops[r]), DELIVERED))

    def _links(self, src: np.ndarray, dst: np.ndarray):
        """Which receivers got it over at least one surviving link, and which lost every link."""
        if self.loss > 0 and len(dst):
            survived = self.rng.random(len(dst)) >= self.loss
            got = np.unique(dst[survived])
            missed = np.setdiff1d(np.unique(dst[~survived]), got, assume_unique=True)
            return got, missed, src[survived], dst[survived]
        return np.unique(dst), dst[:0], src, dst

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


def _sent_order(f: _InFlight) -> int:
    return f.msg.id
