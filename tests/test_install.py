"""The package as a user installs it: a wheel in a fresh virtual environment, used from an
empty folder (scenarios and experiments ship as package data)."""

import site
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_wheel_records_measures_replays_and_sweeps_from_an_empty_folder(tmp_path):
    dist = tmp_path / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(dist),
                    str(ROOT)], check=True, capture_output=True)
    wheel = next(dist.glob("swarmlog-*.whl"))
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    py = env_dir / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", str(wheel)], check=True,
                   capture_output=True)
    # the dependencies are the ones this interpreter has (a venv's or the system's: whichever
    # runs the tests), with no download: its site folders go on the new venv's path, after the
    # venv's own (where the wheel is). A path line in a .pth file runs none of the .pth files in
    # that folder, so the editable install of the source tree stays out.
    child_site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                                capture_output=True, text=True, check=True).stdout.strip()
    ours = {*site.getsitepackages(), sysconfig.get_path("purelib"), sysconfig.get_path("platlib")}
    Path(child_site, "zz_parent_site.pth").write_text("\n".join(sorted(ours)) + "\n")
    exe = env_dir / "bin" / "swarmlog"
    work = tmp_path / "empty"
    work.mkdir()

    def run(*args):
        r = subprocess.run([str(exe), *args], cwd=work, capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, (args, r.stderr)
        return r.stdout
    where = subprocess.run([str(py), "-c", "import swarmlog.sim.config as c; print(c.DATA_DIR)"],
                           cwd=work, capture_output=True, text=True, check=True).stdout.strip()
    assert where.startswith(str(env_dir)), where  # the installed package, not the source tree
    assert "thesis" in run("scenarios") and "smoke" in run("scenarios")
    run("record", "thesis", "-o", "run.mcap", "--set", "robots.count=6", "--set", "run.time_limit=60")
    assert "timeout" in run("info", "run.mcap")
    assert "run.mcap" in run("metrics", "run.mcap")
    run("replay", "run.mcap", "--save", "run.rrd")
    assert (work / "run.rrd").stat().st_size > 1000
    out = run("sweep", "smoke", "-o", "runs")
    assert "8 runs" in out and len(list((work / "runs").glob("*.mcap"))) == 8
    run("record", "scaled", "-o", "big.mcap", "--set", "robots.count=50", "--set", "run.time_limit=20")
