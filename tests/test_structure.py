"""The shape of the house: sim/ in wings whose imports run one way, no circle anywhere, and no
file, function or class past its size."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# sim/'s wings, lowest first: a module imports from its own wing or a lower one
WINGS = ("config", "kernels", "world", "core", "controllers")
MAPPED = {"swarmlog.sim": ROOT / "sim", "swarmlog.recorder": ROOT / "recorder",
          "swarmlog.replay": ROOT / "replay", "swarmlog.metrics": ROOT / "metrics",
          "swarmlog": ROOT / "swarmlog"}


def _module_of(path: Path) -> str:
    for name, folder in sorted(MAPPED.items(), key=lambda kv: -len(kv[0])):
        if folder in path.parents or path.parent == folder:
            rel = path.relative_to(folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            return ".".join([name, *parts])
    raise ValueError(path)


def _modules() -> dict[str, Path]:
    out = {}
    for folder in MAPPED.values():
        for p in folder.rglob("*.py"):
            if "__pycache__" not in p.parts:
                out[_module_of(p)] = p
    return out


MODULES = _modules()


def _imports(path: Path) -> set[str]:
    """Every swarmlog module a file imports, at any depth of the file (lazy imports too)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [f"{node.module}.{a.name}" for a in node.names] + [node.module]
        else:
            continue
        for n in names:
            while n and n not in MODULES:
                n = n.rpartition(".")[0]
            if n and n.startswith("swarmlog"):
                found.add(n)
    return found


GRAPH = {m: _imports(p) - {m} for m, p in MODULES.items()}


def _wing(module: str) -> int | None:
    parts = module.split(".")
    if parts[:2] != ["swarmlog", "sim"] or len(parts) < 3:
        return None
    return WINGS.index(parts[2]) if parts[2] in WINGS else None


def test_no_circle_of_imports_anywhere():
    # a package's __init__ importing its own modules is how a package works, not a circle
    def edges(m):
        return {n for n in GRAPH[m] if not m.startswith(n + ".") and n in GRAPH}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for n in sorted(edges(m)):
            if state.get(n) == 1:
                raise AssertionError("import circle: " + " -> ".join(stack[stack.index(n):] + [n]))
            if n not in state:
                visit(n)
        stack.pop()
        state[m] = 2
    for m in sorted(GRAPH):
        if m not in state:
            visit(m)


def test_sim_wings_import_downwards_only():
    wrong = []
    for m, deps in GRAPH.items():
        w = _wing(m)
        if w is None:
            continue
        for n in deps:
            v = _wing(n)
            if v is not None and v > w:
                wrong.append(f"{m} imports {n} ({WINGS[w]} -> {WINGS[v]})")
    assert not wrong, "\n".join(sorted(wrong))
    assert len({_wing(m) for m in GRAPH if _wing(m) is not None}) == len(WINGS)


def test_the_engine_names_no_controller():
    core = [m for m in GRAPH if _wing(m) is not None and _wing(m) <= WINGS.index("core")]
    for m in core:
        assert not any(n.startswith("swarmlog.sim.controllers") for n in GRAPH[m]), m
    for m in ("swarmlog.metrics", "swarmlog.replay", "swarmlog.palette"):
        for n, deps in GRAPH.items():
            if n.startswith(m):
                assert not any(d.startswith("swarmlog.sim") for d in deps), (n, deps)


LIMITS = {"file": 450, "function": 60, "class": 200}


@pytest.mark.parametrize("folder", ["sim", "recorder", "replay", "metrics"])
def test_no_file_function_or_class_past_its_size(folder):
    over = []
    for p in (ROOT / folder).rglob("*.py"):
        text = p.read_text()
        if len(text.splitlines()) > LIMITS["file"]:
            over.append(f"{p.relative_to(ROOT)}: {len(text.splitlines())} lines")
        for node in ast.walk(ast.parse(text)):
            kind = ("function" if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
                    else "class" if isinstance(node, ast.ClassDef) else None)
            if kind and node.end_lineno - node.lineno + 1 > LIMITS[kind]:
                over.append(f"{p.relative_to(ROOT)}:{node.lineno} {kind} {node.name}: "
                            f"{node.end_lineno - node.lineno + 1} lines")
    assert not over, "\n".join(over)
