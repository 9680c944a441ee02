"""Replay to .rrd, read back with Rerun's own chunk reader, checked against the MCAP."""

import subprocess
import sys
from collections import defaultdict

import numpy as np
import pyarrow as pa
import pytest
import rerun.chunk as rrc
from helpers import INTERRUPTIBLE

from swarmlog.recorder.reader import open_recording
from swarmlog.replay import replay
from swarmlog.replay.entities import ReplayOptions
from swarmlog.replay.style import pack_rgba, state_palette
from swarmlog.session import record
from swarmlog.sim import load_config


@pytest.fixture(scope="module")
def mcap(tmp_path_factory):
    d = tmp_path_factory.mktemp("rp")
    record(load_config(None, ["robots.count=6"], seed=2), d / "r.mcap")
    return d / "r.mcap"


def read_rrd(path):
    """{entity: {component: (ticks, values)}} over all chunks of the recording store."""
    out: dict = defaultdict(lambda: defaultdict(lambda: ([], [])))
    for ch in rrc.RrdReader(path).stream().to_chunks():
        if ch.is_static:
            continue
        rb: pa.RecordBatch = ch.to_record_batch()
        if "tick" not in rb.schema.names:
            continue
        ticks = rb.column("tick").to_pylist()
        for name in rb.schema.names:
            if ":" not in name:
                continue
            vals = rb.column(name).to_pylist()
            for t, v in zip(ticks, vals, strict=True):
                if v is not None:
                    out[ch.entity_path][name][0].append(t)
                    out[ch.entity_path][name][1].append(v)
    return out


def test_replay_to_rrd_matches_the_recording(mcap, tmp_path):
    rrd = tmp_path / "r.rrd"
    info = replay(mcap, save=rrd)
    rec = open_recording(mcap)
    a = rec.robot_arrays()
    data = read_rrd(rrd)
    assert info["ticks"] == rec.ticks
    palette = pack_rgba(state_palette(rec.vocabulary["tasks"]))
    for i in range(rec.n_robots):
        ent = data[f"/world/robots/{i}"]
        ticks, pos = ent["Points2D:positions"]
        assert sorted(ticks) == a["tick"].tolist()  # one pose sample per tick in the MCAP
        order = np.argsort(ticks)
        xy = np.array([p[0] for p in pos])[order]
        np.testing.assert_array_equal(xy[:, 0], a["x"][:, i])
        ct, cols = ent["Points2D:colors"]
        colours = np.array([c[0] for c in cols], dtype=np.uint32)[np.argsort(ct)]
        assert np.array_equal(colours, palette[a["state"][:, i]])  # colour = FSM state at that tick
        assert f"/states/{i}" in data
    bt, bv = data["/plots/battery"]["Scalars:scalars"]
    order = np.argsort(bt)
    np.testing.assert_allclose(np.array(bv)[order], a["battery"], rtol=1e-6)  # a series per robot
    msgs = rec.messages()
    delivered = msgs.filter(msgs["status"] == "delivered")
    for mtype in set(delivered["type"].to_list()):
        ticks, _ = data[f"/world/messages/{mtype}"]["Arrows2D:origins"]
        assert sorted(set(ticks)) == sorted(set(delivered.filter(delivered["type"] == mtype)["tick"].to_list()))
    ev_ticks, _ = data["/events"]["TextLog:text"]
    assert len(set(ev_ticks)) == len(set(rec.events()["tick"].to_list()))


def test_every_k_and_robot_subset(mcap, tmp_path):
    rrd = tmp_path / "k.rrd"
    replay(mcap, save=rrd, opts=ReplayOptions(every=4, robots=(1, 3), trails=False, messages=False))
    rec = open_recording(mcap)
    data = read_rrd(rrd)
    robots = {e for e in data if e.startswith("/world/robots/") and e.count("/") == 3}
    assert robots == {"/world/robots/1", "/world/robots/3"}
    ticks, _ = data["/world/robots/1"]["Points2D:positions"]
    assert len(ticks) == len(range(0, rec.ticks, 4))
    assert not any(e.startswith("/world/messages") for e in data)
    assert "/world/trails" not in data


def test_from_to_window(mcap, tmp_path):
    rrd = tmp_path / "w.rrd"
    replay(mcap, save=rrd, opts=ReplayOptions(start=10.0, end=20.0, messages=False))
    ticks, _ = read_rrd(rrd)["/world/robots/0"]["Points2D:positions"]
    assert min(ticks) == 100 and max(ticks) == 200


def test_incomplete_recording_replays_its_readable_part(mcap, tmp_path):
    data = mcap.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    r = subprocess.run([sys.executable, "-m", "swarmlog.cli", "replay", str(cut), "--save",
                        str(tmp_path / "c.rrd")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "incomplete" in r.stderr
    ticks, _ = read_rrd(tmp_path / "c.rrd")["/world/robots/0"]["Points2D:positions"]
    assert 0 < len(ticks) == open_recording(cut).ticks


@pytest.mark.parametrize("args, needle", [
    (["--robots", "99"], "--robots"),
    (["--robots", "a,b"], "--robots"),
    (["--from", "99999"], "no ticks"),
])
def test_bad_options_are_one_line(mcap, tmp_path, args, needle):
    r = subprocess.run([sys.executable, "-m", "swarmlog.cli", "replay", str(mcap), "--save",
                        str(tmp_path / "x.rrd"), *args], capture_output=True, text=True)
    assert r.returncode == 1 and needle in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_rrd_carries_the_default_blueprint(mcap, tmp_path):
    rrd = tmp_path / "b.rrd"
    replay(mcap, save=rrd, opts=ReplayOptions(messages=False, trails=False))
    reader = rrc.RrdReader(rrd)
    classes = []
    for ch in reader.stream(store=reader.blueprints()[0]).to_chunks():
        rb = ch.to_record_batch()
        if "ViewBlueprint:class_identifier" in rb.schema.names:
            classes += [v[0] for v in rb.column("ViewBlueprint:class_identifier").to_pylist() if v]
    assert sorted(classes) == ["2D", "StateTimeline", "TextLog", "TimeSeries", "TimeSeries", "TimeSeries"]


def test_arena_is_drawn_north_up_and_framed(mcap, tmp_path):
    """Rerun's 2D views draw +y down: /world carries a static y-flip and the arena view is
    rooted above it, framed on the whole arena (in the flipped frame: y from -side to 0)."""
    rrd = tmp_path / "n.rrd"
    replay(mcap, save=rrd, opts=ReplayOptions(messages=False, trails=False))
    side = open_recording(mcap).world["side"]
    reader = rrc.RrdReader(rrd)
    scale = [ch.to_record_batch().column("Transform3D:scale").to_pylist()
             for ch in reader.stream().to_chunks()
             if ch.is_static and ch.entity_path == "/world"]
    assert scale == [[[[1.0, -1.0, 1.0]]]]
    origins, bounds = [], []
    for ch in reader.stream(store=reader.blueprints()[0]).to_chunks():
        rb = ch.to_record_batch()
        if "ViewBlueprint:space_origin" in rb.schema.names:
            origins += [v[0] for v in rb.column("ViewBlueprint:space_origin").to_pylist()]
        if "VisualBounds2D:range" in rb.schema.names:
            bounds += [v[0] for v in rb.column("VisualBounds2D:range").to_pylist()]
    assert "/" in origins and "/world" not in origins
    (b,) = bounds
    assert b["x_range"][0] < 0 < side < b["x_range"][1]
    assert b["y_range"][0] < -side < 0 < b["y_range"][1]


def test_from_window_starts_with_what_was_visited_and_sensed_before(mcap, tmp_path):
    rrd = tmp_path / "late.rrd"
    replay(mcap, save=rrd, opts=ReplayOptions(start=60.0, messages=False, trails=False))
    rec = open_recording(mcap)
    ev = rec.events()
    before = ev.filter((ev["kind"] == "cell_visited") & (ev["tick"] < 600)).height
    data = read_rrd(rrd)
    ticks, boxes = data["/world/cells/visited"]["Boxes2D:centers"]
    first = boxes[int(np.argmin(ticks))]
    assert min(ticks) == 600 and len(first) >= before > 0
    sensed_before = ev.filter((ev["kind"] == "blob_sensed") & (ev["tick"] < 600)).height
    bt, blobs = data["/world/blobs"]["Points2D:positions"]
    assert len(blobs[int(np.argmin(bt))]) == len(rec.world["blobs"]) - sensed_before


def _free_port() -> int:
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_connect_streams_to_a_running_grpc_server(mcap):
    import shutil
    import time
    port = _free_port()
    # its own process group: `rerun` is a launcher that starts the real binary as a child
    server = subprocess.Popen([shutil.which("rerun"), "--serve-grpc", "--port", str(port)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)
    try:
        time.sleep(2.0)
        r = subprocess.run([sys.executable, "-m", "swarmlog.cli", "replay", str(mcap), "--every", "10",
                            "--connect", f"rerun+http://127.0.0.1:{port}/proxy"],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        assert "replayed" in r.stdout and server.poll() is None
    finally:
        import os
        import signal
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=30)


def test_serve_prints_the_url_and_stops_on_ctrl_c(mcap):
    import signal
    proc = subprocess.Popen([sys.executable, "-m", "swarmlog.cli", "replay", str(mcap), "--serve",
                             "--every", "20", "--no-trails"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **INTERRUPTIBLE)
    try:
        lines = []
        for _ in range(20):
            lines.append(proc.stdout.readline())
            if lines[-1].startswith("press Ctrl-C"):
                break
        assert lines[0].startswith("serving: open http://localhost:9090/?url=rerun+http://")
        assert any(ln.startswith("replayed") for ln in lines)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=60)
    assert proc.returncode == 0
