"""Shared test helpers: run a scenario, fingerprint its output."""

from __future__ import annotations

import hashlib

import numpy as np

from swarmlog.sim import Simulation, load_config
from swarmlog.sim.types import TickOutput


def tick_bytes(out: TickOutput) -> bytes:
    parts = [np.int64(out.tick).tobytes()]
    for a in (out.x, out.y, out.theta, out.battery, out.buffer, out.state):
        parts.append(np.ascontiguousarray(a).tobytes())
    parts.append(repr([(t.robot, int(t.src), int(t.dst), t.cause) for t in out.transitions]).encode())
    parts.append(repr([(m.msg, m.receiver, m.hop, m.status) for m in out.messages]).encode())
    parts.append(repr(out.events).encode())
    return b"".join(parts)


def run_digests(overrides: list[str], seed: int, path=None, max_ticks: int | None = None) -> list[str]:
    cfg = load_config(path, overrides, seed=seed)
    sim = Simulation(cfg)
    out = []
    for o in sim.run():
        out.append(hashlib.sha256(tick_bytes(o)).hexdigest())
        if max_ticks is not None and len(out) >= max_ticks:
            break
    return out


def run_all(overrides: list[str], seed: int = 0, path=None):
    cfg = load_config(path, overrides, seed=seed)
    sim = Simulation(cfg)
    outs = list(sim.run())
    return sim, outs


def ros2_file(path):
    """A small MCAP written by someone else (ROS 2 std_msgs/String via mcap-ros2-support)."""
    from mcap_ros2.writer import Writer
    with open(path, "wb") as f:
        w = Writer(f)
        schema = w.register_msgdef("std_msgs/String", "string data")
        for i in range(5):
            w.write_message("/chatter", schema, {"data": f"hi {i}"}, log_time=i)
        w.finish()
    return path
