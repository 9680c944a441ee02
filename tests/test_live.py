"""Live streaming while recording, and the playback settings carried by the blueprint."""

import hashlib
import subprocess
import sys

import rerun.blueprint.components as rrbc
import rerun.chunk as rrc
from test_replay import read_rrd

from swarmlog.replay import replay
from swarmlog.replay.live import LiveObserver, live_stream
from swarmlog.session import record
from swarmlog.sim import load_config

OVERRIDES = ["robots.count=6"]


def _sha(p):
    return hashlib.sha256(p.read_bytes()).hexdigest()


def test_live_stream_equals_replay_and_leaves_the_recording_unchanged(tmp_path):
    cfg = load_config(None, OVERRIDES, seed=4)
    plain = tmp_path / "plain.mcap"
    record(cfg, plain)
    live_rrd = tmp_path / "live.rrd"
    stream = live_stream("live-test", save=live_rrd)
    observers = []

    def make(writer):
        ob = LiveObserver(stream, writer, every=7)
        observers.append(ob)
        return ob
    with_live = tmp_path / "live.mcap"
    record(cfg, with_live, attach=[make])
    stream.flush()
    stream.disconnect()
    assert _sha(with_live) == _sha(plain)  # the viewer is an observer, never a participant
    replay(plain, save=tmp_path / "replay.rrd")
    live, rep = read_rrd(live_rrd), read_rrd(tmp_path / "replay.rrd")
    assert set(live) == set(rep)
    for ent in rep:
        for comp, (ticks, values) in rep[ent].items():
            # the same values at the same ticks (batches may split a tick's rows differently)
            mine = sorted(zip(live[ent][comp][0], map(repr, live[ent][comp][1]), strict=True))
            assert mine == sorted(zip(ticks, map(repr, values), strict=True)), (ent, comp)
    assert len(rep["/world/robots/0"]["Points2D:positions"][0]) == observers[0].drawer.ticks_sent


def test_record_live_cli_without_a_display_is_one_line(tmp_path):
    env = {k: v for k, v in __import__("os").environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = subprocess.run([sys.executable, "-m", "swarmlog.cli", "record", "-q", "--live", "-o",
                        str(tmp_path / "x.mcap"), "--set", "robots.count=3"], capture_output=True,
                       text=True, env=env)
    assert r.returncode == 1 and "--live" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_realtime_paces_the_simulation(tmp_path):
    import time
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "swarmlog.cli", "record", "-q", "--realtime", "20",
                        "-o", str(tmp_path / "rt.mcap"), "--set", "robots.count=3",
                        "--set", "run.time_limit=40"], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    assert r.returncode == 0, r.stderr
    assert wall >= 40 / 20  # 40 simulated seconds at 20x take at least 2 s


def test_blueprint_carries_playback_settings(tmp_path):
    cfg = load_config(None, OVERRIDES, seed=4)
    record(cfg, tmp_path / "r.mcap")
    r = subprocess.run([sys.executable, "-m", "swarmlog.cli", "replay", str(tmp_path / "r.mcap"),
                        "--save", str(tmp_path / "b.rrd"), "--rate", "2", "--loop", "--paused",
                        "--start", "30", "--follow", "2"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    reader = rrc.RrdReader(tmp_path / "b.rrd")
    got, origins = {}, []
    for ch in reader.stream(store=reader.blueprints()[0]).to_chunks():
        rb = ch.to_record_batch()
        for name in rb.schema.names:
            if name.startswith("TimePanelBlueprint:"):
                got[name.split(":")[1]] = rb.column(name).to_pylist()[-1][0]
            if name == "ViewBlueprint:space_origin":
                origins += [v[0] for v in rb.column(name).to_pylist()]
    assert got["playback_speed"] == 2.0
    assert got["play_state"] == rrbc.PlayState.Paused.value
    assert got["loop_mode"] == rrbc.LoopMode.Selection.value
    assert got["time_selection"]["min"] == 30 * 10**9
    assert "/world/follow" in origins
    follow = read_rrd(tmp_path / "b.rrd")["/world/follow"]
    (ticks, xyz), = [v for k, v in follow.items() if "translation" in k]
    robot2 = read_rrd(tmp_path / "b.rrd")["/world/robots/2"]["Points2D:positions"]
    assert sorted(ticks) == sorted(robot2[0])
    (_, scale), = [v for k, v in follow.items() if "scale" in k]
    assert all(s == [[1.0, -1.0, 1.0]] for s in scale)  # undoes /world's flip: north up
