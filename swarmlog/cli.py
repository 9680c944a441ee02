"""The `swarmlog` command: thin typer commands over the library.

Exit codes, the same for every command: 0 done, 1 error (one line on stderr), 2 usage (a
wrong flag or value, typer's own message), 130 interrupted (Ctrl-C; what was done is kept).
"""

from __future__ import annotations

import json
import os
import sys
import time
import traceback
from contextlib import contextmanager
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from swarmlog import (
    EXIT_ERROR,
    EXIT_INTERRUPTED,
    SwarmlogError,
    __version__,
    cannot_write,
    describe_os_error,
    numba_setup,
)
from swarmlog._help import install as _install_help
from swarmlog.interrupts import INTERRUPTED, check, install

_install_help()
app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  context_settings={"help_option_names": ["-h", "--help"]},
                  help="Record, replay and measure robot-swarm experiments.")
_state = {"debug": False, "said": False}
TABLE_SUFFIXES = (".csv", ".parquet", ".json")


def _fail(message: str, err: BaseException | None = None) -> None:
    if _state["debug"] and err is not None:
        traceback.print_exception(err)
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(EXIT_ERROR)


def _interrupted(message: str = "interrupted") -> None:
    typer.echo(message, err=True)
    _state["said"] = True
    raise typer.Exit(EXIT_INTERRUPTED)


@contextmanager
def _errors(interrupted: str = "interrupted"):
    """A command's failures as one line and exit 1: swarmlog's own errors and the operating
    system's (disk full, read-only, permission, a directory where a file was meant); Ctrl-C
    (while the command loads or works) as `interrupted` and exit 130."""
    try:
        yield
    except KeyboardInterrupt:
        _interrupted(interrupted)
    except (SwarmlogError, OSError) as e:
        if INTERRUPTED.is_set():  # the failure came of the Ctrl-C
            _interrupted(interrupted)
        _fail(str(e) if isinstance(e, SwarmlogError) else describe_os_error(e), e)


def _quiet_rerun() -> None:
    """Rerun's own log lines (its file writer's errors, say) stay off the terminal unless asked
    for with RUST_LOG: swarmlog says what went wrong in its one line."""
    os.environ.setdefault("RUST_LOG", "off")


def _version(value: bool) -> None:
    if value:
        typer.echo(f"swarmlog {__version__}")
        raise typer.Exit()


@app.callback()
def main(debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks on errors.")] = False,
         version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                               help="Print the version and exit.")] = False) -> None:
    _state["debug"] = debug
    os.environ.setdefault(numba_setup.ENV, "off")  # no kernel of ours needs numba's BLAS probe


def _writable_file(path: Path, what: str, suffixes: tuple[str, ...] | None = None) -> None:
    """Check an output file's name and folder before any work is done for it."""
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise SwarmlogError(f"{what} {path}: use a {', '.join(suffixes[:-1])} or {suffixes[-1]} "
                            "file name")
    if path.is_dir():
        raise SwarmlogError(f"{what} {path}: is a directory")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise SwarmlogError(f"{what} {path}: no such directory {parent}")
    why = cannot_write(parent)
    if why:
        raise SwarmlogError(f"{what} {path}: cannot write it ({why})")


def _kernels() -> None:
    """The compiled kernels, built ahead of time once per version (aot.py), before a command
    that runs them imports them."""
    from swarmlog import aot
    aot.ensure(say=lambda line: typer.echo(line, err=True))


@app.command()
def record(
    scenario: Annotated[Path | None, typer.Argument(
        metavar="SCENARIO", help="Scenario TOML, or a bundled scenario's name (`swarmlog "
        "scenarios`). Default: the thesis scenario (N=20, 2emin, 2tmin, strategy 1).")] = None,
    output: Annotated[Path | None, typer.Option("-o", "--output", metavar="FILE",
                                                help="MCAP file to write. Default: <scenario>-s<seed>.mcap.")] = None,
    seed: Annotated[int | None, typer.Option("--seed", metavar="N", min=0,
                                             help="Random seed (overrides run.seed).")] = None,
    set_: Annotated[list[str] | None, typer.Option("--set", metavar="KEY=VALUE",
                                                   help="Override a scenario key, e.g. robots.count=14. Repeatable.")] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing file.")] = False,
    quiet: Annotated[bool, typer.Option("-q", "--quiet", help="No progress bar.")] = False,
    live: Annotated[bool, typer.Option("--live", help="Stream to a Rerun viewer while recording (spawned, or --connect / --serve).")] = False,
    connect: Annotated[str | None, typer.Option("--connect", metavar="ADDR", help="With --live: a running viewer's address.")] = None,
    serve: Annotated[bool, typer.Option("--serve", help="With --live: serve Rerun's web viewer.")] = False,
    realtime: Annotated[float | None, typer.Option("--realtime", metavar="FACTOR", min=0.001,
                                                   help="Pace the run to FACTOR x real time (1 = real time).")] = None,
) -> None:
    """Run one simulation and write it to one MCAP file.

    Ctrl-C ends the file cleanly (outcome `interrupted`, readable) and exits 130."""
    with _errors("interrupted before the recording started: nothing written"):
        _kernels()
        from swarmlog.session import record as do_record
        from swarmlog.sim.config import config_hash, load_config
        check()
        cfg = load_config(scenario, set_ or [], seed)
        out = output or Path(f"{cfg.name}-s{cfg.run.seed}.mcap")
        if (connect or serve) and not live:
            raise SwarmlogError("--connect and --serve go with --live")
        attach = []
        if live:
            _quiet_rerun()
            from swarmlog.replay.live import LiveObserver, live_stream
            stream = live_stream(f"{config_hash(cfg)}-s{cfg.run.seed}", serve=serve, connect=connect,
                                 side=float(cfg.arena.side),
                                 on_serving=lambda url: typer.echo(f"serving: open http://localhost:9090/?url={url}"))
            attach.append(lambda writer: LiveObserver(stream, writer))
        with _progress("recording", sim_time=cfg.run.dt, quiet=quiet) as progress:
            res = do_record(cfg, out, force=force, progress=progress, realtime=realtime,
                            attach=attach)
    typer.echo(f"{res.outcome}: {res.sim_seconds:.1f} s simulated in {res.wall_seconds:.2f} s "
               f"({res.realtime_factor:.0f}x real time), {res.size:,} bytes -> {res.path}")
    if res.compiled_s is not None:
        typer.echo(f"note: {res.compiled_s:.1f} s of that compiled the simulator's kernels, once: "
                   "later runs load them from the cache", err=True)
    if res.outcome == "interrupted":
        _state["said"] = True
        raise typer.Exit(EXIT_INTERRUPTED)


def _about(path: Path) -> str:
    """A bundled file's first sentence, from its leading comment block."""
    text = []
    for line in path.read_text(encoding="utf-8").splitlines():
        if not line.startswith("#"):
            break
        text.append(line.lstrip("#").strip())
    words = " ".join(text)
    end = words.find(". ")
    return words if end < 0 else words[:end + 1]


@app.command()
def scenarios() -> None:
    """List the bundled scenarios and experiments (give their names where a file is asked for)."""
    import shutil
    import textwrap

    from swarmlog.sim.config import bundled
    found = {kind: bundled(kind) for kind in ("scenarios", "experiments")}
    width = max(len(n) for files in found.values() for n in files)
    columns = max(60, shutil.get_terminal_size().columns)
    for kind, files in found.items():
        typer.echo(f"{kind}:")
        for name, path in files.items():
            typer.echo(textwrap.fill(_about(path), columns, initial_indent=f"  {name:<{width}}  ",
                                     subsequent_indent=" " * (width + 4)))


@app.command()
def info(
    recording: Annotated[Path, typer.Argument(metavar="RECORDING", help="A swarmlog MCAP file.")],
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
) -> None:
    """What is in a recording: config, seed, duration, channels, message counts, outcome."""
    with _errors():
        from swarmlog.recorder.info import render, summarize
        from swarmlog.recorder.reader import open_recording
        check()
        s = summarize(open_recording(recording, robots=False))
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
    """The table, written beside its name and renamed: a failure (a full disk) leaves no
    half-written file under the name."""
    ext = path.suffix.lower()
    tmp = path.with_name(path.name + ".part")
    try:
        if ext == ".csv":
            df.write_csv(tmp)
        elif ext == ".parquet":
            df.write_parquet(tmp)
        else:
            df.write_json(tmp)
        tmp.replace(path)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise SwarmlogError(describe_os_error(e, path)) from None


class Per(StrEnum):
    run = "run"
    robot = "robot"


@app.command()
def metrics(
    recordings: Annotated[list[Path], typer.Argument(metavar="RECORDINGS", help="MCAP files or folders of them.")],
    per: Annotated[Per, typer.Option("--per", help="The table to show and write: one row per run or per robot.")] = Per.run,
    output: Annotated[Path | None, typer.Option("-o", "--output", metavar="FILE",
                                                help="Write the whole table (every column): .csv, .parquet or .json.")] = None,
    compare_: Annotated[str | None, typer.Option("--compare", metavar="KEYS",
                                                 help="Group by config keys and compare the groups, e.g. strategy or energy,robots.count.")] = None,
    plot: Annotated[Path | None, typer.Option("--plot", metavar="DIR", help="With --compare: write the figures (PNG, SVG) into DIR.")] = None,
    jobs: Annotated[int, typer.Option("-j", "--jobs", metavar="N", min=1, help="Processes.")] = 2,
) -> None:
    """Compute every thesis metric from recordings; compare groups with --compare.

    The terminal shows the columns that fit its width; --output writes them all."""
    with _errors():
        _kernels()
        from swarmlog.metrics import compare, measure
        from swarmlog.metrics.report_table import print_compare, print_table
        check()
        if output is not None:
            _writable_file(output, "--output", TABLE_SUFFIXES)
        if plot is not None and not compare_:
            raise SwarmlogError("--plot goes with --compare")
        with _progress("measuring") as progress:
            m = measure(recordings, jobs=jobs, progress=progress)
        for _path, err in m.errors:
            typer.echo(f"error: {err}", err=True)
        if compare_:
            from swarmlog.metrics.compare import resolve_keys
            keys = resolve_keys(compare_, m)
            summary, tests = compare(m, keys)
            print_compare(summary, tests, keys)
            table = summary.join(tests.drop("groups"), on=["scope", "metric"], how="left")
        else:
            table = m.runs if per == Per.run else m.robots
            print_table(table, per.value, m)
        if output is not None:
            _write_frame(table, output)
            typer.echo(f"wrote {table.height} row{'s' * (table.height != 1)} x {table.width} columns -> {output}")
        if compare_ and plot:
            from swarmlog.metrics.compare import plot_comparison
            written = plot_comparison(m, keys, plot)
            typer.echo(f"{len(written)} figure files -> {plot}")
        for p in m.runs.filter(~m.runs["complete"])["path"].to_list():
            typer.echo(f"warning: {p} is incomplete: measured on its readable part", err=True)
    if m.errors:
        raise typer.Exit(EXIT_ERROR)


@app.command()
def replay(
    recording: Annotated[Path, typer.Argument(metavar="RECORDING", help="A swarmlog MCAP file.")],
    save: Annotated[Path | None, typer.Option("-o", "--save", metavar="FILE", help="Write an .rrd file (open it with `rerun FILE`), no viewer.")] = None,
    serve: Annotated[bool, typer.Option("--serve", help="Serve Rerun's web viewer and print its URL.")] = False,
    connect: Annotated[str | None, typer.Option("--connect", metavar="ADDR", help="Stream to a running viewer (rerun+http://host:9876/proxy).")] = None,
    start: Annotated[float | None, typer.Option("--from", metavar="S", min=0, help="Start at this simulated second.")] = None,
    end: Annotated[float | None, typer.Option("--to", metavar="S", min=0, help="End at this simulated second.")] = None,
    robots: Annotated[str | None, typer.Option("--robots", metavar="IDS", help="Only these robots, e.g. 1,3,5.")] = None,
    every: Annotated[int, typer.Option("--every", metavar="K", min=1, help="Keep one tick in K of the per-tick data.")] = 1,
    no_trails: Annotated[bool, typer.Option("--no-trails", help="Do not draw trails.")] = False,
    no_messages: Annotated[bool, typer.Option("--no-messages", help="Do not draw message arrows.")] = False,
    rate: Annotated[float | None, typer.Option("--rate", metavar="R", min=0.001, help="Playback speed (2 = twice real time).")] = None,
    loop: Annotated[bool, typer.Option("--loop", help="Loop the playback.")] = False,
    paused: Annotated[bool, typer.Option("--paused", help="Open paused.")] = False,
    play_from: Annotated[float | None, typer.Option("--start", metavar="S", min=0, help="Select the time from S seconds on (the viewer starts there).")] = None,
    follow: Annotated[int | None, typer.Option("--follow", metavar="ID", min=0, help="Add a view that follows this robot.")] = None,
) -> None:
    """Replay a recording into the Rerun viewer (spawned, served or connected) or an .rrd file."""
    with _errors():
        _kernels()
        _quiet_rerun()
        from swarmlog.replay import replay as do_replay
        from swarmlog.replay.entities import Playback, ReplayOptions
        check()
        if sum(x is not None and x is not False for x in (save, connect, serve or None)) > 1:
            raise SwarmlogError("choose one of --save, --serve and --connect")
        if save is not None:
            _writable_file(save, "--save")
        ids = None
        if robots:
            try:
                ids = tuple(int(v) for v in robots.split(",") if v.strip())
            except ValueError:
                raise SwarmlogError(f"--robots {robots!r}: expected ids like 1,3,5") from None
        opts = ReplayOptions(start=start, end=end, robots=ids, every=every, trails=not no_trails,
                             messages=not no_messages, follow=follow)
        pb = Playback(rate=rate, loop=loop, paused=paused, start=play_from)
        got = do_replay(recording, save=save, serve=serve, connect=connect, opts=opts, playback=pb,
                        on_serving=lambda url: typer.echo(f"serving: open http://localhost:9090/?url={url}"))
    if not got["complete"]:
        typer.echo(f"warning: {recording} is incomplete ({got['problem']}): replayed its readable part",
                   err=True)
    where = f"-> {save} (open it with `rerun {save}`)" if save else ("-> viewer" if not serve else "served")
    typer.echo(f"replayed {got['ticks']} ticks of {got['robots']} robots {where}")
    if serve:
        try:  # Ctrl-C right after the prompt still ends cleanly
            typer.echo("press Ctrl-C to stop serving")
            while True:
                time.sleep(1)
        except KeyboardInterrupt:
            pass


@app.command()
def sweep(
    experiment: Annotated[Path, typer.Argument(metavar="EXPERIMENT", help="Experiment TOML, or a bundled experiment's name (`swarmlog scenarios`: thesis, smoke, ...).")],
    output: Annotated[Path, typer.Option("-o", "--output", metavar="DIR", help="Folder for the recordings and index.parquet.")],
    jobs: Annotated[int, typer.Option("-j", "--jobs", metavar="N", min=1, help="Local worker processes.")] = 2,
    dask: Annotated[str | None, typer.Option("--dask", metavar="ADDR", help="Run on a Dask cluster: tcp://scheduler:8786 (workers write to -o).")] = None,
) -> None:
    """Run a parameter grid x seeds, one MCAP per run; rerun the same command to resume.

    Ctrl-C stops it (exit 130): finished runs are kept, the rest run on the next call."""
    t0 = time.perf_counter()
    with _errors():
        _kernels()
        from swarmlog.sweep import load_experiment
        from swarmlog.sweep import sweep as do_sweep
        check()
        exp = load_experiment(experiment)
        with _progress(f"sweep {exp.name}") as progress:
            res = do_sweep(exp, output, jobs=jobs, dask=dask, progress=progress,
                           notice=lambda text: typer.echo(f"warning: {text}", err=True))
    typer.echo(f"{exp.name}: {res.total} runs, {res.skipped} already done, {res.done} run now "
               f"({res.failed} failed) in {time.perf_counter() - t0:.1f} s -> {output} "
               f"(index: {res.index.name})")
    if res.interrupted:
        _interrupted("interrupted: rerun the same command to resume")
    if res.failed:
        raise typer.Exit(EXIT_ERROR)


@app.command()
def report(
    runs: Annotated[list[Path], typer.Argument(metavar="RUNS", help="Folders (or files) of recordings.")],
    output: Annotated[Path, typer.Option("-o", "--output", metavar="DIR", help="Folder for report.html, report.md and the figures.")],
    jobs: Annotated[int, typer.Option("-j", "--jobs", metavar="N", min=1, help="Processes for the metrics and the figures.")] = 2,
) -> None:
    """The thesis's figures and tables from folders of recordings, written to DIR.

    report.html is one self-contained page (figures inline as SVG); report.md shows PNGs."""
    with _errors():
        _kernels()
        from swarmlog.metrics.report import report as do_report
        check()
        with _progress("measuring") as progress:
            path = do_report(runs, output, jobs=jobs, progress=progress)
    typer.echo(f"report -> {path.with_suffix('.html')} and {path}")


def run() -> None:
    """Console entry point: an unexpected failure is still one line (the traceback with --debug)."""
    install()
    try:
        app()
    except SystemExit as e:
        if e.code == EXIT_INTERRUPTED and not _state["said"]:  # typer's own exit on Ctrl-C
            typer.echo("interrupted", err=True)
        raise
    except KeyboardInterrupt:
        typer.echo("interrupted", err=True)
        raise SystemExit(EXIT_INTERRUPTED) from None
    except Exception as e:  # noqa: BLE001
        if INTERRUPTED.is_set():  # a library turned the Ctrl-C into an error of its own
            typer.echo("interrupted", err=True)
            raise SystemExit(EXIT_INTERRUPTED) from None
        if _state["debug"]:
            raise
        typer.echo(f"error: internal error: {type(e).__name__}: {e} (run with --debug for the traceback)",
                   err=True)
        raise SystemExit(EXIT_ERROR) from None


if __name__ == "__main__":
    run()
