"""The README as a newcomer uses it: every Python block runs as written, saved as a script, and
CI runs the README's test command, from a new virtual environment."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
BLOCKS = re.findall(r"```python\n(.*?)```", README, flags=re.S)


def test_the_readme_has_python_blocks():
    assert BLOCKS


@pytest.mark.parametrize("k", range(len(BLOCKS)))
def test_every_python_block_runs_as_a_script(tmp_path, k):
    script = tmp_path / f"readme_block_{k}.py"
    script.write_text(BLOCKS[k], encoding="utf-8")
    r = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "Traceback" not in r.stderr


def _bash_blocks() -> list[str]:
    return re.findall(r"```bash\n(.*?)```", README, flags=re.S)


def test_ci_runs_the_readmes_test_command_in_a_new_venv():
    tests = [b.strip() for b in _bash_blocks() if "pytest" in b]
    assert len(tests) == 1, "one test command in the README"
    command = tests[0]
    assert command.startswith("python3 -m venv .venv && . .venv/bin/activate && ")
    ci = (ROOT / ".ci/run").read_text(encoding="utf-8")
    assert command in ci  # exactly that command
    assert ci.index("rm -rf .venv") < ci.index(command)  # from a new venv, every time
    main = [b.strip() for b in _bash_blocks() if "swarmlog record" in b and "pip install" in b]
    assert main and main[0].startswith("python3 -m venv .venv && . .venv/bin/activate && ")
