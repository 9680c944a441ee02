"""What is in a recording, like `mcap info` / `ros2 bag info`."""

from __future__ import annotations

from swarmlog.recorder.reader import Recording


def summarize(rec: Recording) -> dict:
    dt = rec.dt
    chans = []
    for ci in sorted(rec.channels.values(), key=lambda c: c.topic):
        span = ((ci.last_ns - ci.first_ns) / 1e9) if ci.count > 1 else 0.0
        chans.append({"topic": ci.topic, "schema": ci.schema, "encoding": ci.encoding,
                      "messages": ci.count, "rate_hz": round(ci.count / span, 3) if span > 0 else None})
    ticks = rec.channels.get("/robots/state")
    n_ticks = ticks.count if ticks else 0
    return {
        "path": str(rec.path),
        "scenario": rec.config.get("name", ""),
        "controller": rec.controller,
        "seed": rec.seed,
        "swarmlog_version": rec.config_record.get("swarmlog_version"),
        "schema_version": rec.config_record.get("schema_version"),
        "config_hash": rec.config_record.get("config_hash"),
        "library": rec.header_library,
        "robots": rec.n_robots,
        "energy": rec.config["energy"]["level"],
        "timeout": rec.config["task"]["timeout"],
        "strategy": rec.derived.get("strategy_name"),
        "future_work": future_work(rec.config),
        "ticks": n_ticks,
        "duration_s": round(n_ticks * dt, 3),
        "outcome": rec.outcome,
        "complete": rec.complete,
        "problem": rec.problem,
        "size_bytes": rec.size,
        "channels": chans,
    }


def future_work(cfg: dict) -> list[str]:
    """The thesis's future-work extensions this run has on (docs/future-work.md); older
    recordings have none."""
    task, robots = cfg.get("task", {}), cfg.get("robots", {})
    on = []
    if robots.get("buffer_capacity", 1) != 1 or task.get("multi_collect"):
        on.append(f"buffer {robots.get('buffer_capacity')}"
                  + (" with multi_collect" if task.get("multi_collect") else ""))
    ch = cfg.get("chargers", {})
    if ch.get("count", 0):
        on.append(f"{ch['count']} energy robots ({ch.get('mode')})")
    if task.get("exchange", "fixed") != "fixed":
        on.append(f"{task['exchange']} exchange points")
    if cfg.get("recovery", {}).get("enabled"):
        on.append(f"data-loss recovery (lease {cfg['recovery'].get('lease')} s)")
    return on


def render(s: dict) -> str:
    state = "complete" if s["complete"] else f"INCOMPLETE: {s['problem']}"
    lines = [
        f"path:        {s['path']}",
        f"scenario:    {s['scenario']} (seed {s['seed']}, config {s['config_hash']})",
        f"controller:  {s['controller']['name']} {s['controller']['version']}",
        f"written by:  {s['library']} (schema v{s['schema_version']})",
        f"robots:      {s['robots']}   energy {s['energy']}   timeout {s['timeout']}"
        f"   strategy {s['strategy']}",
        *([f"extensions:  {', '.join(s['future_work'])}"] if s.get("future_work") else []),
        f"duration:    {s['duration_s']:.1f} s simulated ({s['ticks']} ticks)",
        f"outcome:     {s['outcome']}",
        f"file:        {s['size_bytes']:,} bytes, {state}",
        "channels:",
    ]
    w = max(len(c["topic"]) for c in s["channels"])
    for c in s["channels"]:
        rate = f"{c['rate_hz']:.2f} Hz" if c["rate_hz"] else ("once" if c["messages"] == 1 else "-")
        lines.append(f"  {c['topic']:<{w}}  {c['messages']:>7} msgs  {rate:>10}  "
                     f"{c['schema']} ({c['encoding']})")
    return "\n".join(lines)
