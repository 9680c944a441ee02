"""The scenario and experiment files: where the bundled ones are, and reading them."""

from __future__ import annotations

import functools
import pickle
import tomllib
from pathlib import Path

import swarmlog.data
from swarmlog.sim.config.models import ConfigError

DATA_DIR = Path(swarmlog.data.__file__).resolve().parent  # data/, installed as swarmlog.data
THESIS_SCENARIO = DATA_DIR / "scenarios" / "thesis.toml"


def bundled(kind: str) -> dict[str, Path]:
    """The shipped files of a kind ("scenarios" or "experiments"), by name."""
    return {p.stem: p for p in sorted((DATA_DIR / kind).glob("*.toml"))}


def find_file(name: str | Path, kind: str) -> Path:
    """A scenario or experiment given as a path, or by the name of a bundled one."""
    p = Path(name)
    if p.is_file():
        return p
    ship = bundled(kind)
    if str(name) in ship:
        return ship[str(name)]
    what = kind[:-1]
    raise ConfigError(f"{name}: no such {what} file, nor a bundled {what} "
                      f"(bundled: {', '.join(ship) or 'none'}; see `swarmlog scenarios`)")


@functools.lru_cache(maxsize=256)
def _parsed(text: str) -> bytes:
    return pickle.dumps(tomllib.loads(text), protocol=pickle.HIGHEST_PROTOCOL)


def parse_toml(text: str) -> dict:
    """`tomllib.loads(text)`, a new dict each call, parsed once per distinct text: a sweep
    reads the same scenario, the thesis defaults and the same `--set` values for each of its
    runs (540 parses of the defaults took 0.4 s before its first run; unpickling the parse
    takes ~2% of parsing it again). Raises what tomllib raises."""
    return pickle.loads(_parsed(text))  # noqa: S301 - our own bytes, made just above


def read_toml(path: str | Path) -> dict:
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{p}: no such scenario file")
    try:
        return parse_toml(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ConfigError(f"{p}: not valid TOML ({e})") from None


# what a scaled world derives from N: not inherited from the thesis defaults when scaling
SCALED_DERIVES = (("arena", "side"), ("world", "sinks"), ("world", "docks"),
                  ("world", "exchange_points"), ("world", "blobs"))


@functools.cache
def _thesis_text() -> str:
    return THESIS_SCENARIO.read_text(encoding="utf-8")


def defaults(scaled: bool = False) -> dict:
    """The thesis scenario's values (data/scenarios/thesis.toml), the base every scenario is
    read over; without what a scaled world derives when `scaled`."""
    base = parse_toml(_thesis_text())
    if scaled:
        for section, key in SCALED_DERIVES:
            base[section].pop(key, None)
    return base
