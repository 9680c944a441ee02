"""Loading a scenario: TOML over the thesis defaults, --set overrides, validation, resolution."""

from __future__ import annotations

import hashlib
import json
import tomllib
import typing
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from swarmlog.sim.config.files import THESIS_SCENARIO, defaults, find_file, parse_toml, read_toml
from swarmlog.sim.config.models import Config, ConfigError
from swarmlog.sim.config.resolve import resolve

_UNION_TAGS = {"str", "float", "int", "bool", "function-after[_level()]", "tuple[float, float]"}


def _describe(err: ValidationError) -> str:
    first = err.errors()[0]
    # pydantic appends the union member tried ("str", "float") to the location: drop it
    loc = ".".join(str(p) for p in first["loc"] if p not in _UNION_TAGS)
    msg = first["msg"].removeprefix("Value error, ")
    if first["type"] == "extra_forbidden":
        msg = "unknown key"
    elif "input" in first and not isinstance(first["input"], dict | list):
        msg = f"{msg} (got {first['input']!r})"
    more = len(err.errors()) - 1
    return f"{loc or 'config'}: {msg}" + (f" (and {more} more problem{'s' * (more > 1)})" if more else "")


def parse_value(text: str) -> Any:
    """A --set value as TOML would read it; bare words stay strings."""
    try:
        return parse_toml(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _check_key(key: str) -> None:
    """A --set key must name a scenario key: say which part does not, and what is there."""
    model: type[BaseModel] | None = Config
    for depth, part in enumerate(key.split(".")):
        if model is None:
            raise ConfigError(f"--set {key}: {'.'.join(key.split('.')[:depth])} is a value, not a section")
        fields = {f.alias or name: f for name, f in model.model_fields.items()}
        if part not in fields:
            where = ".".join(key.split(".")[:depth]) or "a scenario"
            raise ConfigError(f"--set {key}: unknown key {part!r}; {where} has "
                              f"{', '.join(sorted(fields))}")
        ann = fields[part].annotation
        options = (ann, *typing.get_args(ann))  # an optional section: its model among them
        model = next((a for a in options if isinstance(a, type) and issubclass(a, BaseModel)), None)


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    data = json.loads(json.dumps(data))  # deep copy of plain data
    for item in overrides:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--set {item!r}: expected key=value, e.g. robots.count=14")
        _check_key(key)
        node = data
        parts = key.split(".")
        for p in parts[:-1]:
            nxt = node.setdefault(p, {})
            if not isinstance(nxt, dict):
                raise ConfigError(f"{key}: {p} is not a section")
            node = nxt
        node[parts[-1]] = parse_value(value.strip())
    return data




def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(base[k], v) if isinstance(v, dict) and isinstance(base.get(k), dict) else v
    return out


def from_dict(data: dict, overrides: list[str] | None = None, seed: int | None = None) -> Config:
    """A scenario (plain data, as read from TOML) over the thesis defaults, with `--set`
    overrides and the seed, validated and resolved."""
    data = apply_overrides(data, overrides or [])
    if seed is not None:
        data.setdefault("run", {})["seed"] = seed
    arena = data.get("arena")
    scaled = isinstance(arena, dict) and arena.get("scale_with_robots") is True
    data = _merge(defaults(scaled), data)
    try:
        text = json.dumps(data, allow_nan=True)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"config: a value TOML allows but a scenario cannot hold ({e})") from None
    try:
        cfg = Config.model_validate_json(text)
    except ValidationError as e:
        raise ConfigError(_describe(e)) from None
    return resolve(cfg)


def load_config(path: str | Path | None = None, overrides: list[str] | None = None,
                seed: int | None = None) -> Config:
    """Read a scenario TOML (the thesis default when path is None) and resolve it."""
    if path is not None:
        path = find_file(path, "scenarios")
    data = read_toml(path if path is not None else THESIS_SCENARIO)
    data.setdefault("name", Path(path).stem if path is not None else "thesis")
    return from_dict(data, overrides, seed)


def config_dict(cfg: Config) -> dict:
    """The resolved scenario, every key (an absent optional section is left out)."""
    return cfg.model_dump(mode="json", by_alias=True,
                          exclude={"threshold"} if cfg.threshold is None else None)


def config_hash(cfg: Config) -> str:
    """Stable hash of the resolved config (seed included)."""
    blob = json.dumps(config_dict(cfg), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:16]
