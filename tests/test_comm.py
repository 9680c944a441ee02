"""The radio: gossip with a hop limit, loss, and persistent messages (virtual stigmergy)."""

import numpy as np

from swarmlog.sim.controllers.thesis.vocabulary import Msg
from swarmlog.sim.core.types import DELIVERED, DROPPED
from swarmlog.sim.world.radio import Radio


def radio(n, loss=0.0, hop_limit=8, seed=0):
    return Radio(n, 3.0, hop_limit, loss, np.random.default_rng(seed), side=30.0)


def run(r, positions, ticks, start=1):
    """Step the radio over a list of position arrays (one per tick, the last one repeated)."""
    got = []
    for k in range(ticks):
        pos = positions[min(k, len(positions) - 1)]
        deliveries, records = r.step(np.asarray(pos, float), np.ones(r.n, bool), start + k)
        got += [(start + k, who, m.id) for who, m in deliveries]
    return got


FAR = [[1.0, 1.0], [20.0, 20.0]]
NEAR = [[1.0, 1.0], [2.0, 1.0]]


def test_an_ordinary_broadcast_never_reaches_a_robot_that_comes_into_range_later():
    r = radio(2)
    r.send(Msg.RELAY_REQUEST, 0, -1, 0, ())
    assert run(r, [FAR, FAR, NEAR], 5) == []


def test_a_persistent_request_reaches_a_newcomer_until_it_expires_or_is_retired():
    r = radio(2)
    r.send(Msg.RELAY_REQUEST, 0, -1, 0, (), until=10)
    assert run(r, [FAR, FAR, NEAR], 5) == [(3, 1, 0)]  # heard as soon as it came into range
    late = radio(2)
    late.send(Msg.RELAY_REQUEST, 0, -1, 0, (), until=2)
    assert run(late, [FAR, FAR, FAR, NEAR], 6) == []  # it came after the request expired
    gone = radio(2)
    gone.send(Msg.RELAY_REQUEST, 0, -1, 0, (), until=10)
    run(gone, [FAR], 2)
    gone.retire(0, Msg.RELAY_REQUEST)
    assert run(gone, [NEAR], 3, start=3) == []


def test_a_persistent_addressed_message_is_carried_to_its_addressee():
    # 0 -> 2 with nobody in between; robot 1 passes by 0, then by 2
    r = radio(3)
    r.send(Msg.RELAY_ACCEPT, 0, 2, 0, (), until=20)
    near0 = [[1.0, 1.0], [2.0, 1.0], [20.0, 20.0]]
    near2 = [[1.0, 1.0], [19.0, 20.0], [20.0, 20.0]]
    assert run(r, [near0, near0, near2], 5) == [(3, 2, 0)]
    assert r.active == []  # consumed


def test_persistent_messages_keep_the_hop_limit_and_loss():
    line = [[1.0 + 2.5 * k, 1.0] for k in range(12)]  # neighbours only, 2.5 m apart
    r = radio(12, hop_limit=4)
    r.send(Msg.RELAY_REQUEST, 0, -1, 0, (), until=50)
    got = {who for _, who, _ in run(r, [line], 20)}
    assert got == {1, 2, 3, 4}
    lossy = radio(2, loss=0.5, seed=3)
    lossy.send(Msg.RELAY_REQUEST, 0, -1, 0, (), until=50)
    status = []
    for k in range(30):
        _, recs = lossy.step(np.asarray(NEAR), np.ones(2, bool), k + 1)
        status += [rec.status for rec in recs]
        if DELIVERED in status:
            break
    assert status.count(DELIVERED) == 1 and status[-1] == DELIVERED
    assert all(s == DROPPED for s in status[:-1])  # dropped deliveries are retried, and logged


def _traffic(exact: bool, seed: int = 7, box: float = 14.5):
    """A swarm of 60 moving robots (within `box` m of the arena's corner), muted ones among
    them, sending ordinary and persistent broadcasts and addressed messages and retiring some,
    for 120 ticks: every record, and the radio."""
    rng = np.random.default_rng(seed)
    r = Radio(60, 3.0, 4, 0.0, np.random.default_rng(0), side=15.0, period=3)
    r.exact = exact
    pos = rng.uniform(0.5, box, (60, 2))
    out = []
    for t in range(120):
        pos = np.clip(pos + rng.normal(0, 0.3, pos.shape), 0.5, box)
        hear = rng.random(60) > 0.1
        deliveries, records = r.step(pos, hear, t)
        out.append(([(who, m.id) for who, m in deliveries],
                    [(rec.msg.id, rec.receiver, rec.hop, rec.status) for rec in records]))
        for _ in range(rng.integers(0, 4)):
            sender, kind = int(rng.integers(60)), rng.integers(3)
            addressee = int(rng.integers(60)) if kind == 2 else -1
            until = -1 if kind == 0 else t + int(rng.integers(1, 40))
            rec = r.send(Msg.RELAY_REQUEST if kind < 2 else Msg.RELAY_ACCEPT, sender, addressee,
                         t, (), until=until)
            out.append(rec.msg.id)
        if rng.random() < 0.1:
            r.retire(int(rng.integers(60)), Msg.RELAY_REQUEST)
        out.append(sorted(f.msg.id for f in r.active))
    return out, r


def test_the_compiled_spread_of_every_persistent_message_is_the_one_at_a_time_spread():
    # without loss the radio spreads its persistent messages in one compiled pass a tick; the
    # one-at-a-time path (the lossy radio's) at loss 0 is the reference: the same deliveries,
    # hops and records in the same order, and the same messages left in flight
    exact, one_by_one = _traffic(True)[0], _traffic(False)[0]
    assert sum(len(tick[1]) for tick in exact if isinstance(tick, tuple)) > 300
    assert exact == one_by_one


def test_the_compiled_spread_in_a_crowd_grows_its_neighbourhood_buffer():
    # 60 robots within 3 m of each other: some 3,500 neighbours a tick, past the buffer the
    # compiled pass starts with (16 a robot); it grows it and gives what the reference gives
    (exact, r), one_by_one = _traffic(True, box=2.5), _traffic(False, box=2.5)[0]
    assert len(r._indices) > 16 * 60 + 16
    assert sum(len(tick[1]) for tick in exact if isinstance(tick, tuple)) > 300
    assert exact == one_by_one
