"""The CLI as a newcomer meets it: tables that fit the terminal, comparisons that say what their
numbers mean, one clear line for every mistake, and --help like a well-kept tool's."""

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from swarmlog.metrics import compare
from swarmlog.metrics.api import Measured
from swarmlog.metrics.report_table import print_compare
from swarmlog.metrics.stats import SHIFT_CONVENTION, TOO_FEW
from swarmlog.session import record
from swarmlog.sim import load_config

ROOT = Path(__file__).resolve().parents[1]
COMMANDS = ("record", "info", "metrics", "replay", "sweep", "report", "scenarios")


def cli(*args, cwd=None, columns: int | None = None, **kw):
    env = dict(os.environ)
    if columns:
        env["COLUMNS"] = str(columns)
    return subprocess.run([sys.executable, "-m", "swarmlog.cli", *args], capture_output=True,
                          text=True, cwd=cwd, env=env, **kw)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Four short runs in a folder with a long path: two energy levels x two seeds."""
    d = tmp_path_factory.mktemp("a-rather-long-folder-name") / "and-a-subfolder-too"
    d.mkdir()
    for energy in ("emin", "2emin"):
        for seed in (0, 1):
            cfg = load_config(None, ["robots.count=6", "run.time_limit=40",
                                     f"energy.level={energy}"], seed=seed)
            record(cfg, d / f"e-{energy}-seed{seed}.mcap")
    return d


@pytest.mark.parametrize("width", [80, 100, 140])
def test_the_runs_table_fits_the_terminal_and_names_every_run(runs, width):
    r = cli("metrics", str(runs), "-j", "1", columns=width)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert max(len(x) for x in lines) <= width, "\n".join(lines)
    for p in runs.glob("*.mcap"):
        assert p.name in r.stdout  # the file, whole: its name is its identity
    assert re.search(r"\benergy\b", lines[2])  # the varied value has a column
    assert "emin" in r.stdout and "2emin" in r.stdout
    if width == 80:
        assert "--output FILE writes every column" in r.stdout


def test_the_robot_table_fits_too(runs):
    r = cli("metrics", str(runs), "--per", "robot", "-j", "1", columns=90)
    assert r.returncode == 0 and max(len(x) for x in r.stdout.splitlines()) <= 90


def _groups(values: dict[str, list[float]]) -> Measured:
    rows = [{"path": f"{g}-{k}", "cfg:task.timeout": g, "units_deposited": v, "stuck_events": np.nan}
            for g, vals in values.items() for k, v in enumerate(vals)]
    runs = pl.DataFrame(rows)
    robots = runs.select("path", "cfg:task.timeout").with_columns(distance=pl.lit(1.0))
    return Measured(robots, runs, [], ["task.timeout"])


def test_one_sign_convention_and_too_few_runs_in_words(capsys):
    # a clear fall from tmin to tmax, with 6 runs a side: the shift is negative, "lower"
    m = _groups({"tmin": [50, 49, 51, 50, 52, 48], "tmax": [40, 41, 39, 40, 42, 38]})
    summary, tests = compare(m, ["task.timeout"], metrics=("units_deposited", "stuck_events"))
    t = tests.row(0, named=True)
    assert t["shift"] < 0 and t["ci_high"] < 0 and t["verdict"] == "lower"
    assert t["direction"] == "timeout tmax vs timeout tmin"
    assert set(summary["metric"]) == {"units_deposited"}  # an empty metric is left out, not nan
    # two runs a side: no interval exists; said in words, never [-inf, inf]
    few = _groups({"tmin": [50, 49], "tmax": [40, 41]})
    summary2, tests2 = compare(few, ["task.timeout"], metrics=("units_deposited",))
    assert tests2.row(0, named=True)["verdict"] == TOO_FEW
    print_compare(summary2, tests2, ["task.timeout"])
    out = " ".join(capsys.readouterr().out.split())
    assert TOO_FEW in out and "inf" not in out and "nan" not in out.lower()
    assert SHIFT_CONVENTION in out


def test_compare_on_the_command_line_states_its_convention(runs):
    r = cli("metrics", str(runs), "--compare", "energy", "-j", "1", columns=100)
    assert r.returncode == 0, r.stderr
    text = " ".join(r.stdout.split())
    assert SHIFT_CONVENTION in text and "highest" not in text
    assert "nan" not in text.lower() and "inf]" not in text and "no test;" not in text
    assert "energy emin" in text and "energy 2emin" in text


@pytest.mark.parametrize("args, says", [
    (["record", "--set", "no.such.key=1"], "--set no.such.key: unknown key 'no'; a scenario has"),
    (["record", "--set", "robots.nope=1"], "unknown key 'nope'; robots has"),
    (["record", "--set", "energy.level=banana"], "energy.level: must be one of emin, 2emin, emax"),
    (["metrics", "RUNS", "-o", "t.xlsx"], "--output t.xlsx: use a .csv, .parquet or .json file name"),
    (["metrics", "RUNS", "-o", "missing/sub/m.csv"], "no such directory missing/sub"),
    (["replay", "RUN", "--from", "500", "-o", "x.rrd"], "no ticks from 500 s on: the recording holds 0 to"),
    (["report", "EMPTY", "-o", "rep"], "no recordings (*.mcap) in EMPTY"),
    (["record", "-o", "ADIR", "--force"], "ADIR: is a directory"),
])
def test_mistakes_are_one_clear_line_before_any_work(runs, tmp_path, args, says):
    (tmp_path / "EMPTY").mkdir()
    (tmp_path / "ADIR").mkdir()
    run = str(next(runs.glob("*.mcap")))
    args = [run if a == "RUN" else str(runs) if a == "RUNS" else a for a in args]
    r = cli(*args, cwd=tmp_path)
    assert r.returncode == 1, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and says in lines[0] and "Value error" not in lines[0], r.stderr
    assert r.stdout == ""  # nothing computed and printed before the failure
    assert not (tmp_path / "rep").exists()  # a failed report leaves no empty folder


def test_writing_a_table_says_where(runs, tmp_path):
    r = cli("metrics", str(runs), "-o", str(tmp_path / "t.csv"), "-j", "1")
    assert r.returncode == 0 and "wrote 4 rows x" in r.stdout and str(tmp_path / "t.csv") in r.stdout


def test_report_names_both_files(runs, tmp_path):
    r = cli("report", str(runs), "-o", str(tmp_path / "rep"), "-j", "1")
    assert r.returncode == 0, r.stderr
    assert "report.html" in r.stdout and "report.md" in r.stdout
    assert (tmp_path / "rep/report.html").exists()
    assert "report.html" in cli("report", "--help", columns=120).stdout


def test_sweep_time_is_the_commands_wall_time(tmp_path):
    import time
    t0 = time.perf_counter()
    r = cli("sweep", "smoke", "-o", str(tmp_path / "s"), "-j", "2")
    wall = time.perf_counter() - t0
    assert r.returncode == 0, r.stderr
    said = float(re.search(r"in ([\d.]+) s", r.stdout).group(1))
    assert said <= wall and said >= 0.7 * wall - 1.0, (said, wall)  # the start is counted


@pytest.mark.parametrize("command", [None, *COMMANDS])
def test_help_reads_like_a_well_kept_cli(command):
    args = [command] if command else []
    r = cli(*args, "-h", columns=120)
    assert r.returncode == 0, r.stderr
    text = r.stdout
    assert "<bool>" not in text and "<list[" not in text and "<float range>" not in text
    usage = next(line for line in text.splitlines() if "Usage:" in line)
    assert "{" not in usage and "[OPTIONS]" in usage, usage  # arguments in capitals, no braces
    assert "<path>" not in text and "<str>" not in text and "<int>" not in text
    assert cli(*args, "--help", columns=120).stdout == text


def test_every_help_paragraph_wraps_to_the_terminal():
    # --help keeps a newline inside a docstring's paragraph as a hard break (it cut the report
    # command's summary at "report.html (one" in `swarmlog --help`): a paragraph is one line
    import typer

    from swarmlog.cli import app
    commands = typer.main.get_command(app).commands
    assert set(commands) >= set(COMMANDS)
    for name, command in commands.items():
        for paragraph in (command.help or "").split("\n\n"):
            assert "\n" not in paragraph.strip(), (name, paragraph)


def test_every_output_is_o_and_jobs_are_at_least_one(runs):
    for command in ("record", "metrics", "sweep", "report", "replay"):
        assert re.search(r"--(output|save)\s.*-o\b", cli(command, "-h", columns=160).stdout), command
    r = cli("metrics", str(runs), "-j", "0")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "run|robot" in cli("metrics", "-h", columns=160).stdout


def test_scenario_descriptions_are_whole_sentences_about_this_repository():
    r = cli("scenarios", columns=100)
    assert r.returncode == 0
    entries = re.split(r"\n  (?=\S)", r.stdout)
    for e in entries:
        text = " ".join(e.split())
        if text.endswith(":"):
            continue
        assert text.endswith("."), text
        assert "SPEC" not in text and "issue" not in text, text


def test_info_loads_neither_numba_nor_polars(runs):
    # `swarmlog info` on a small file walks it in plain Python (recorder/walk.py) and reads
    # the outcome from the end record: no compiled kernels to load, no frames to build
    path = sorted(runs.glob("*.mcap"))[0]
    code = ("import sys; from swarmlog import main; sys.argv = ['swarmlog', 'info', sys.argv[1]]\n"
            "try:\n    main()\nexcept SystemExit as e:\n    assert not e.code, e.code\n"
            "print('LOADED', sorted(m for m in ('numba', 'polars', 'scipy') if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "outcome:" in r.stdout and "LOADED []" in r.stdout, r.stdout


def test_record_skips_numbas_blas_probe_and_scipy_still_works(tmp_path):
    # numba's first compiled call imports scipy.linalg to look for BLAS, which no kernel of
    # ours uses: the CLI turns the probe off (swarmlog/numba_setup.py); a library user, or
    # SWARMLOG_NUMBA_BLAS=on, keeps numba as it is; scipy itself still imports afterwards
    code = ("import sys; from swarmlog import main\n"
            "sys.argv = ['swarmlog', 'record', '-o', sys.argv[1], '--force', '--set', 'run.time_limit=2']\n"
            "try:\n    main()\nexcept SystemExit as e:\n    assert not e.code, e.code\n"
            "print('LINALG', 'scipy.linalg' in sys.modules)\n"
            "from scipy import stats; print('P', stats.mannwhitneyu([1, 2, 3], [4, 5, 6]).pvalue)")
    env = {k: v for k, v in os.environ.items() if k != "SWARMLOG_NUMBA_BLAS"}
    seen = {}
    for blas in ("", "on"):
        out = tmp_path / f"t{blas}.mcap"
        r = subprocess.run([sys.executable, "-c", code, str(out)], capture_output=True, text=True,
                           env=env | ({"SWARMLOG_NUMBA_BLAS": blas} if blas else {}))
        assert r.returncode == 0, r.stderr
        assert "P 0.1" in r.stdout, r.stdout
        seen[blas] = "LINALG True" in r.stdout
    assert seen == {"": False, "on": True}
    assert (tmp_path / "t.mcap").read_bytes() == (tmp_path / "ton.mcap").read_bytes()


def test_the_installed_command_skips_teardown_and_loses_nothing(tmp_path):
    # the console script (swarmlog.console) ends with os._exit after the command: what it
    # printed into a pipe, the recording, the exit code, a thread still writing and an exit
    # handler are all there, as with the interpreter's own exit (swarmlog.main)
    files = {}
    for entry in ("main", "console"):
        out = tmp_path / f"{entry}.mcap"
        r = subprocess.run([sys.executable, "-c", f"import swarmlog; swarmlog.{entry}()", "record",
                            "-o", str(out), "--set", "run.time_limit=2"],
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        assert "simulated" in r.stdout + r.stderr, (r.stdout, r.stderr)
        files[entry] = out.read_bytes()
        bad = subprocess.run([sys.executable, "-c", f"import swarmlog; swarmlog.{entry}()", "record",
                              "--seed", "-1"], capture_output=True, text=True)
        assert bad.returncode == 2 and bad.stderr.strip(), bad.stderr
    assert files["main"] == files["console"]
    late = tmp_path / "late.txt"
    code = ("import atexit, sys, threading, time, swarmlog\n"
            f"atexit.register(lambda: open({str(late)!r}, 'a').write('exit handler\\n'))\n"
            "def slow():\n    time.sleep(0.3)\n"
            f"    open({str(late)!r}, 'a').write('thread\\n')\n"
            "threading.Thread(target=slow).start()\n"
            "sys.argv = ['swarmlog', '--version']\nswarmlog.console()")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.startswith("swarmlog "), (r.stdout, r.stderr)
    assert late.read_text() == "thread\nexit handler\n"
