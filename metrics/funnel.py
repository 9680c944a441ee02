"""The relay funnel, from the log alone: what became of every relay request.

A gatherer's request (`relay_request`, payload `request` id) reaches some robots, gets
applicants (`available_response`), a selection (the first `relay_accept`), maybe fallbacks
(later accepts to other applicants), acknowledgements (`relay_confirm`), declines and
withdrawals, and ends in a hand-off (`data_transferred`) or not. Everything is matched by the
request id the payloads carry; recordings from before `relay_confirm` existed still measure
(their acknowledgements are 0, and a hand-off is matched to its gatherer's latest request).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import polars as pl

from swarmlog.recorder.reader import event_rows

RELAY_TYPES = ("relay_request", "available_response", "relay_accept", "relay_confirm",
               "relay_decline", "relay_withdraw", "relay_release")

# per run: totals and rates (a rate is None where its denominator is 0)
FUNNEL_RUN = ("requests_sent", "request_reach", "applicants_per_request", "requests_answered",
              "selections", "accepts_delivered", "accepts_acknowledged", "handoffs",
              "handoffs_per_request", "first_choice_success", "fallbacks_tried",
              "fallbacks_succeeded", "fallback_success", "declines", "withdrawals",
              "requests_unserved", "relayer_share",
              # counts behind the funnel figure: requests that got at least so far
              "n_reached", "n_heard", "n_answered", "n_accept_delivered", "n_confirmed")
# per robot
FUNNEL_ROBOT = ("requests_sent", "applications", "times_selected", "handoffs_as_gatherer",
                "handoffs_as_relayer", "declines_sent", "withdrawals_sent")


@dataclass
class _Request:
    gatherer: int
    tick: int
    reached: int = 0  # deliveries: the radio delivers a request to a robot at most once
    applicants: set = field(default_factory=set)
    accepts: list = field(default_factory=list)  # robots accepted, in order
    delivered: set = field(default_factory=set)  # robots an accept reached
    confirmed: set = field(default_factory=set)
    handoff_to: int = -1


def _relay_rows(msgs: pl.DataFrame):
    """(tick, type, sender, addressee, receiver, status, request id) of the relay messages;
    the id is read from the payload's JSON by one vectorised pattern (payloads are written
    with sorted keys, no spaces)."""
    keep = msgs["type"].is_in(RELAY_TYPES)
    cols = [msgs[c].filter(keep).to_list() for c in
            ("tick", "type", "sender", "addressee", "receiver", "status")]
    rid = (msgs["payload"].filter(keep).str.extract(r'"request":(-?\d+)')
           .cast(pl.Int64, strict=False).fill_null(-1).to_list())
    return zip(*cols, rid, strict=True)


class Funnel:
    """The relay funnel accumulated over a run's message batches, in order (`add`), then
    matched with its hand-offs (`result`)."""

    def __init__(self, n: int):
        self.n = n
        self.reqs: dict[int, _Request] = {}
        self.robot = {k: np.zeros(n, np.int64) for k in FUNNEL_ROBOT}

    def add(self, msgs: pl.DataFrame) -> None:
        reqs, robot = self.reqs, self.robot
        for t, typ, snd, adr, rcv, st, rid in _relay_rows(msgs):
            if typ == "relay_request":
                if st == "sent":
                    reqs.setdefault(rid, _Request(snd, t))
                    robot["requests_sent"][snd] += 1
                elif st == "delivered" and rid in reqs:
                    reqs[rid].reached += 1
                continue
            q = reqs.get(rid)
            if st == "sent":
                self._sent(typ, snd, adr, q)
            elif st == "delivered" and q is not None and rcv == adr:
                if typ == "available_response":
                    q.applicants.add(snd)
                elif typ == "relay_accept":
                    q.delivered.add(rcv)
                    robot["times_selected"][rcv] += 1
                elif typ == "relay_confirm":
                    q.confirmed.add(snd)

    def _sent(self, typ: str, snd: int, adr: int, q: _Request | None) -> None:
        if typ == "available_response":
            self.robot["applications"][snd] += 1
        elif typ == "relay_accept" and q is not None:
            q.accepts.append(adr)
        elif typ == "relay_decline":
            self.robot["declines_sent"][snd] += 1
        elif typ == "relay_withdraw":
            self.robot["withdrawals_sent"][snd] += 1

    def result(self, transfers: list[tuple[int, int, dict]],
               deposits: tuple[int, int]) -> tuple[dict, dict[str, np.ndarray]]:
        """(per-run funnel, per-robot counts) given the `data_transferred` events (tick,
        gatherer, data) and the units deposited (by gatherers, by relayers)."""
        _match_handoffs(self.reqs, transfers, self.robot)
        return _summary(list(self.reqs.values()), self.n, self.robot, deposits), self.robot


def _match_handoffs(reqs: dict[int, _Request], transfers: list[tuple[int, int, dict]],
                    robot: dict[str, np.ndarray]) -> None:
    latest: dict[int, list[tuple[int, int]]] = {}
    for rid, q in reqs.items():
        latest.setdefault(q.gatherer, []).append((q.tick, rid))
    for t, g, d in transfers:
        rid = int(d.get("request", -1))
        if rid not in reqs:  # older recordings: the gatherer's latest request before the hand-off
            before = [r for tk, r in latest.get(g, []) if tk <= t]
            rid = max(before, key=lambda r: reqs[r].tick) if before else -1
        if rid in reqs:
            reqs[rid].handoff_to = int(d["to"])
        robot["handoffs_as_gatherer"][g] += 1
        robot["handoffs_as_relayer"][int(d["to"])] += 1


def _rate(a: float, b: float) -> float | None:
    return a / b if b else None


def funnel(msgs: pl.DataFrame, events: pl.DataFrame, n: int,
           deposits: tuple[int, int]) -> tuple[dict, dict[str, np.ndarray]]:
    """(per-run funnel, per-robot counts) of a whole run. `deposits` is (by gatherers, by
    relayers)."""
    f = Funnel(n)
    f.add(msgs)
    return f.result(event_rows(events, "data_transferred"), deposits)


def _summary(qs: list[_Request], n: int, robot: dict[str, np.ndarray],
             deposits: tuple[int, int]) -> dict:
    sent = len(qs)
    handoffs = sum(q.handoff_to >= 0 for q in qs)
    selected = [q for q in qs if q.accepts]
    first_ok = sum(q.handoff_to == q.accepts[0] for q in selected)
    fb_tried = sum(len(q.accepts) - 1 for q in selected)
    fb_ok = sum(q.handoff_to in q.accepts[1:] for q in selected)
    g, r = deposits
    return {
        "requests_sent": sent,
        "request_reach": _rate(sum(q.reached for q in qs), sent * max(n - 1, 1)),
        "applicants_per_request": _rate(sum(len(q.applicants) for q in qs), sent),
        "requests_answered": _rate(sum(bool(q.applicants) for q in qs), sent),
        "selections": len(selected),
        "accepts_delivered": _rate(sum(len(q.delivered) for q in qs), sum(len(q.accepts) for q in qs)),
        "accepts_acknowledged": _rate(sum(len(q.confirmed) for q in qs), sum(len(q.accepts) for q in qs)),
        "handoffs": handoffs,
        "handoffs_per_request": _rate(handoffs, sent),
        "first_choice_success": _rate(first_ok, len(selected)),
        "fallbacks_tried": fb_tried,
        "fallbacks_succeeded": fb_ok,
        "fallback_success": _rate(fb_ok, fb_tried),
        "declines": int(robot["declines_sent"].sum()),
        "withdrawals": int(robot["withdrawals_sent"].sum()),
        "requests_unserved": sent - handoffs,
        "relayer_share": _rate(r, g + r),
        "n_reached": sum(q.reached for q in qs),
        "n_heard": sum(q.reached > 0 for q in qs),
        "n_answered": sum(bool(q.applicants) for q in qs),
        "n_accept_delivered": sum(bool(q.delivered) for q in qs),
        "n_confirmed": sum(bool(q.confirmed) for q in qs),
    }
