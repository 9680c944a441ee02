"""The `swarmlog` command: thin typer commands over the library."""

from __future__ import annotations

import json
import sys
import traceback
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer

from swarmlog import SwarmlogError, __version__

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Record, replay and measure robot-swarm experiments.")
_state = {"debug": False}


def _fail(err: BaseException) -> None:
    if _state["debug"]:
        traceback.print_exception(err)
    typer.echo(f"error: {err}", err=True)
    raise typer.Exit(1)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"swarmlog {__version__}")
        raise typer.Exit()


@app.callback()
def main(debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks on errors.")] = False,
         version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                               help="Print the version.")] = False) -> None:
    _state["debug"] = debug


@app.command()
def record(
    scenario: Annotated[Path | None, typer.Argument(
        help="Scenario TOML, or a bundled scenario's name (`swarmlog scenarios`); default: "
             "the thesis scenario (N=20, 2emin, 2tmin, strategy 1).")] = None,
    output: Annotated[Path | None, typer.Option("-o", "--output",
                                                help="MCAP file to write (default: <scenario>-s<seed>.mcap).")] = None,
    seed: Annotated[int | None, typer.Option("--seed", help="Random seed (overrides run.seed).")] = None,
    set_: Annotated[list[str] | None, typer.Option("--set", help="Override a key: --set robots.count=14 (repeatable).")] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing file.")] = False,
    quiet: Annotated[bool, typer.Option("-q", "--quiet", help="No progress bar.")] = False,
    live: Annotated[bool, typer.Option("--live", help="Stream to a Rerun viewer while recording (spawned, or --connect / --serve).")] = False,
    connect: Annotated[str | None, typer.Option("--connect", help="With --live: a running viewer's address.")] = None,
    serve: Annotated[bool, typer.Option("--serve", help="With --live: serve Rerun's web viewer.")] = False,
    realtime: Annotated[float | None, typer.Option("--realtime", min=0.001, help="Pace the simulation to FACTOR x real time (1 = real time).")] = None,
) -> None:
    """Run one simulation and write it to one MCAP file."""
    from swarmlog.session import record as do_record
    from swarmlog.sim.config import config_hash, load_config
    try:
        cfg = load_config(scenario, set_ or [], seed)
        out = output or Path(f"{cfg.name}-s{cfg.run.seed}.mcap")
        if (connect or serve) and not live:
            raise SwarmlogError("--connect and --serve go with --live")
        attach = []
        if live:
            from swarmlog.replay.live import LiveObserver, live_stream
            stream = live_stream(f"{config_hash(cfg)}-s{cfg.run.seed}", serve=serve, connect=connect,
                                 side=float(cfg.arena.side),
                                 on_serving=lambda url: typer.echo(f"serving: open http://localhost:9090/?url={url}"))
            attach.append(lambda writer: LiveObserver(stream, writer))
        with _progress("recording", sim_time=cfg.run.dt, quiet=quiet) as progress:
            res = do_record(cfg, out, force=force, progress=progress, realtime=realtime,
                            attach=attach)
    except SwarmlogError as e:
        _fail(e)
    typer.echo(f"{res.outcome}: {res.sim_seconds:.1f} s simulated in {res.wall_seconds:.2f} s "
               f"({res.realtime_factor:.0f}x real time), {res.size:,} bytes -> {res.path}")


@app.command()
def scenarios() -> None:
    """List the bundled scenarios and experiments (use their names where a file is asked for)."""
    from swarmlog.sim.config import bundled
    found = {kind: bundled(kind) for kind in ("scenarios", "experiments")}
    width = max(len(n) for files in found.values() for n in files)
    for kind, files in found.items():
        typer.echo(f"{kind}:")
        for name, path in files.items():
            first = next((ln.lstrip("# ").strip() for ln in path.read_text().splitlines()
                          if ln.startswith("#")), "")
            typer.echo(f"  {name:<{width}}  {first}")


@app.command()
def info(
    recording: Annotated[Path, typer.Argument(help="A swarmlog MCAP file.")],
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
) -> None:
    """What is in a recording: config, seed, duration, channels, message counts, outcome."""
    from swarmlog.recorder.info import render, summarize
    from swarmlog.recorder.reader import open_recording
    try:
        s = summarize(open_recording(recording))
    except SwarmlogError as e:
        _fail(e)
    typer.echo(json.dumps(s, indent=2) if as_json else render(s))
    if not s["complete"]:
        typer.echo(f"warning: {recording} is incomplete ({s['problem']})", err=True)


@contextmanager
def _progress(label: str, sim_time: float | None = None, quiet: bool = False):
    """A progress bar on a terminal (stderr), as a callback `progress(done, total)`; None when
    quiet or not a terminal. With `sim_time` (seconds per step) it shows simulated seconds."""
    if quiet or not sys.stderr.isatty():
        yield None
        return
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )
    if sim_time is None:
        columns = (MofNCompleteColumn(), TimeRemainingColumn())
    else:
        columns = (TextColumn("{task.fields[sim]:>8.1f} s simulated"), TimeElapsedColumn())
    with Progress(TextColumn(f"[bold]{label}"), BarColumn(), *columns, transient=True) as bar:
        task = bar.add_task(label, total=None, sim=0.0)

        def update(done: int, total: int, *_) -> None:
            bar.update(task, completed=done, total=total, sim=done * (sim_time or 0.0))
        yield update


def _write_frame(df, path: Path) -> None:
    ext = path.suffix.lower()
    if ext == ".csv":
        df.write_csv(path)
    elif ext == ".parquet":
        df.write_parquet(path)
    elif ext == ".json":
        df.write_json(path)
    else:
        raise SwarmlogError(f"--out {path}: use a .csv, .parquet or .json file name")


@app.command()
def metrics(
    recordings: Annotated[list[Path], typer.Argument(help="MCAP files or folders of them.")],
    per: Annotated[str, typer.Option("--per", help="Table to show and write: run or robot.")] = "run",
    out: Annotated[Path | None, typer.Option("--out", help="Write the table: .csv, .parquet or .json.")] = None,
    compare_: Annotated[str | None, typer.Option("--compare", help="Group by config keys, e.g. strategy,robots.count.")] = None,
    plot: Annotated[Path | None, typer.Option("--plot", help="With --compare: write box plots (PNG, SVG) here.")] = None,
    jobs: Annotated[int, typer.Option("-j", "--jobs", help="Processes.")] = 2,
) -> None:
    """Compute every thesis metric from recordings; compare groups with --compare."""
    from swarmlog.metrics import box_plots, compare, measure
    from swarmlog.metrics.report_table import print_compare, print_table
    if per not in ("run", "robot"):
        _fail(SwarmlogError("--per takes run or robot"))
    try:
        with _progress("measuring") as progress:
            m = measure(recordings, jobs=jobs, progress=progress)
        for _path, err in m.errors:
            typer.echo(f"error: {err}", err=True)
        if compare_:
            from swarmlog.metrics.compare import resolve_keys
            keys = resolve_keys(compare_, m)
            summary, tests = compare(m, keys)
            print_compare(summary, tests)
            if out:
                _write_frame(summary.join(tests.drop("groups"), on=["scope", "metric"], how="left"), out)
            if plot:
                from swarmlog.metrics.compare import funnel_plot, thesis_figures
                written = (thesis_figures(m, keys, plot) + funnel_plot(m, keys, plot)
                           + box_plots(m, keys, plot / "every_metric"))
                typer.echo(f"{len(written)} plot files -> {plot}")
        else:
            df = m.runs if per == "run" else m.robots
            print_table(df, per)
            if out:
                _write_frame(df, out)
        incomplete = m.runs.filter(~m.runs["complete"])["path"].to_list()
        for p in incomplete:
            typer.echo(f"warning: {p} is incomplete: measured on its readable part", err=True)
    except SwarmlogError as e:
        _fail(e)
    if m.errors:
        raise typer.Exit(1)


@app.command()
def replay(
    recording: Annotated[Path, typer.Argument(help="A swarmlog MCAP file.")],
    save: Annotated[Path | None, typer.Option("--save", help="Write an .rrd file, no viewer.")] = None,
    serve: Annotated[bool, typer.Option("--serve", help="Serve Rerun's web viewer and print its URL.")] = False,
    connect: Annotated[str | None, typer.Option("--connect", help="Stream to a running viewer (rerun+http://host:9876/proxy).")] = None,
    start: Annotated[float | None, typer.Option("--from", help="Start at this simulated second.")] = None,
    end: Annotated[float | None, typer.Option("--to", help="End at this simulated second.")] = None,
    robots: Annotated[str | None, typer.Option("--robots", help="Only these robots, e.g. 1,3,5.")] = None,
    every: Annotated[int, typer.Option("--every", min=1, help="Keep one tick in K of the per-tick data.")] = 1,
    no_trails: Annotated[bool, typer.Option("--no-trails", help="Do not draw trails.")] = False,
    no_messages: Annotated[bool, typer.Option("--no-messages", help="Do not draw message arrows.")] = False,
    rate: Annotated[float | None, typer.Option("--rate", min=0.001, help="Playback speed (2 = twice real time).")] = None,
    loop: Annotated[bool, typer.Option("--loop", help="Loop the playback.")] = False,
    paused: Annotated[bool, typer.Option("--paused", help="Open paused.")] = False,
    play_from: Annotated[float | None, typer.Option("--start", help="Select the time from S seconds on (the viewer starts there).")] = None,
    follow: Annotated[int | None, typer.Option("--follow", help="Add a view that follows this robot.")] = None,
) -> None:
    """Replay a recording into the Rerun viewer (spawned, served, connected) or an .rrd file."""
    from swarmlog.replay import replay as do_replay
    from swarmlog.replay.entities import ReplayOptions
    if sum(x is not None and x is not False for x in (save, connect, serve or None)) > 1:
        _fail(SwarmlogError("choose one of --save, --serve and --connect"))
    try:
        ids = None
        if robots:
            try:
                ids = tuple(int(v) for v in robots.split(",") if v.strip())
            except ValueError:
                raise SwarmlogError(f"--robots {robots!r}: expected ids like 1,3,5") from None
        from swarmlog.replay.entities import Playback
        opts = ReplayOptions(start=start, end=end, robots=ids, every=every, trails=not no_trails,
                             messages=not no_messages, follow=follow)
        pb = Playback(rate=rate, loop=loop, paused=paused, start=play_from)
        info = do_replay(recording, save=save, serve=serve, connect=connect, opts=opts, playback=pb,
                         on_serving=lambda url: typer.echo(f"serving: open http://localhost:9090/?url={url}"))
    except SwarmlogError as e:
        _fail(e)
    if not info["complete"]:
        typer.echo(f"warning: {recording} is incomplete ({info['problem']}): replayed its readable part",
                   err=True)
    where = f"-> {save}" if save else ("-> viewer" if not serve else "served")
    typer.echo(f"replayed {info['ticks']} ticks of {info['robots']} robots {where}")
    if serve:
        import time
        try:  # Ctrl-C right after the prompt still ends cleanly
            typer.echo("press Ctrl-C to stop serving")
            while True:
                time.sleep(1)
        except KeyboardInterrupt:
            pass


@app.command()
def sweep(
    experiment: Annotated[Path, typer.Argument(help="Experiment TOML, or a bundled experiment's name (see `swarmlog scenarios`: thesis, smoke, relay_reach, future_*).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Folder for the recordings and index.parquet.")],
    jobs: Annotated[int, typer.Option("-j", "--jobs", min=1, help="Local worker processes.")] = 2,
    dask: Annotated[str | None, typer.Option("--dask", help="Run on a Dask cluster: tcp://scheduler:8786 (workers write to -o).")] = None,
) -> None:
    """Run a parameter grid x seeds, one MCAP per run; rerun to resume."""
    from swarmlog.sweep import load_experiment
    from swarmlog.sweep import sweep as do_sweep
    try:
        exp = load_experiment(experiment)
        with _progress(f"sweep {exp.name}") as progress:
            res = do_sweep(exp, output, jobs=jobs, dask=dask, progress=progress)
    except SwarmlogError as e:
        _fail(e)
    typer.echo(f"{exp.name}: {res.total} runs, {res.skipped} already done, {res.done} run now "
               f"({res.failed} failed) in {res.wall_s:.1f} s -> {output} (index: {res.index.name})")
    if res.interrupted:
        typer.echo("interrupted: rerun the same command to resume", err=True)
        raise typer.Exit(130)
    if res.failed:
        raise typer.Exit(1)


@app.command()
def report(
    runs: Annotated[list[Path], typer.Argument(help="Folders (or files) of recordings.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Folder for report.md and the figures.")],
    jobs: Annotated[int, typer.Option("-j", "--jobs", min=1, help="Processes for the metrics.")] = 2,
) -> None:
    """Regenerate the thesis's figures and tables from a folder of recordings."""
    from swarmlog.metrics.report import report as do_report
    try:
        with _progress("measuring") as progress:
            path = do_report(runs, output, jobs=jobs, progress=progress)
    except SwarmlogError as e:
        _fail(e)
    typer.echo(f"report -> {path}")


def run() -> None:
    """Console entry point: an unexpected failure is still one line (the traceback with --debug)."""
    try:
        app()
    except SystemExit:
        raise
    except KeyboardInterrupt:
        typer.echo("interrupted", err=True)
        raise SystemExit(130) from None
    except Exception as e:  # noqa: BLE001
        if _state["debug"]:
            raise
        typer.echo(f"error: internal error: {type(e).__name__}: {e} (run with --debug for the traceback)",
                   err=True)
        raise SystemExit(2) from None


if __name__ == "__main__":
    run()
