"""swarmlog's kernels compiled ahead of time: one shared library, loaded without numba.

A process that runs kernels through numba pays for numba itself before its first tick: its
import (some 0.4 s on the 2-core machine) and its compiler's set-up, which even a cache load
needs (0.3 s more). That is most of what `swarmlog record` spends on a thesis run. So the
kernels a command calls from Python are declared with their argument types
(`njit(aot="(f8[::1], i8) -> none")`, numba_setup.py), compiled once by numba's ahead-of-time
compiler (numba.pycc) into one extension module, and loaded from it: a process that finds the
module never imports numba unless it calls a kernel the module lacks (numba_setup.py says
what happens then). The compiled code is numba's own, so a run's bytes do not change
(tests/test_aot.py compares them with the JIT's; bench/digests.py with the pinned ones).

The module is built by `ensure()`, which the CLI's commands that run kernels call before
anything else, once per version: the key hashes the kernels' source, numba's and numpy's
versions, the interpreter and the processor (it is compiled for this one). A build takes some
25 s, in a child process, under a lock (parallel sweeps and test workers wait for one build).
It is written beside its place, sealed (size and sha256) and moved in whole; a module whose
seal does not hold is built again, and a build removes other versions' modules untouched for
30 days. The cache is $SWARMLOG_CACHE (default $XDG_CACHE_HOME/swarmlog, else
~/.cache/swarmlog). A build that fails (no C compiler) leaves a note, so it is not tried on
every command, and says so in one line; one stopped by a signal, a timeout or a full disk is
tried again next time. Either way the kernels run through numba's JIT as before.
SWARMLOG_AOT=off turns all of this off (the test suite runs so, and tests this path apart).

Signatures, one string a version: `(arg, ...) -> ret`, where an arg is a scalar `i8`, `f8` or
`b1`; an array `<dtype>[:]` (any strides) or `<dtype>[::1]` (C-contiguous), a colon more per
dimension (`f8[:, ::1]`), with dtypes i8 i4 i2 u2 u1 f8 f4 b1; `bytes`; or a tuple `(a, b)`.
`ret` is one of those or `none`. A call is checked against them before it reaches compiled
code, which does not check (a float32 array read as float64 would crash the process): an
argument that matches no version goes to numba instead."""

from __future__ import annotations

import functools
import hashlib
import importlib.machinery
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from swarmlog import describe_os_error, os_cause

ENV = "SWARMLOG_AOT"  # "off": numba's JIT only, nothing built or loaded
CACHE_ENV = "SWARMLOG_CACHE"
MODULE = "swarmlog_kernels"
# every module that defines kernels through numba_setup.njit (the build imports them all)
KERNEL_MODULES = ("swarmlog.sim.kernels.exact", "swarmlog.sim.kernels.grid",
                  "swarmlog.sim.kernels.ledger", "swarmlog.sim.kernels.search",
                  "swarmlog.sim.kernels.motion", "swarmlog.recorder.wire",
                  "swarmlog.recorder.container", "swarmlog.recorder.walk_jit")
# and what the compiled module depends on besides their own source: the constants they compile
# in, the declarations' reader and the build
_ALSO_HASHED = ("swarmlog.sim.kernels.lanes", "swarmlog.recorder.layout",
                "swarmlog.numba_setup", "swarmlog.aot", "swarmlog.aot_build")
BUILD_TIMEOUT_S = 600
TRANSIENT = 75  # the build's exit status when a full disk or the like stopped it (EX_TEMPFAIL)


def enabled() -> bool:
    return os.environ.get(ENV, "on") != "off"


def cache_dir() -> Path:
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "swarmlog"


def _source_files() -> list[Path]:
    """The files of KERNEL_MODULES and _ALSO_HASHED as installed, found without importing them
    (importing swarmlog.sim would define the kernels, which asks for this key): each package's
    folder (sim/ and recorder/ are mapped in from elsewhere, pyproject's package-dir) and the
    rest of the name."""
    import swarmlog
    roots = {"swarmlog": Path(swarmlog.__file__).parent}
    for sub in ("sim", "recorder"):
        roots[f"swarmlog.{sub}"] = Path(importlib.util.find_spec(f"swarmlog.{sub}").origin).parent
    files = []
    for name in (*KERNEL_MODULES, *_ALSO_HASHED):
        package = next(r for r in ("swarmlog.sim", "swarmlog.recorder", "swarmlog")
                       if name.startswith(r + "."))
        files.append(roots[package].joinpath(*name[len(package) + 1:].split(".")).with_suffix(".py"))
    return files


@functools.cache
def key() -> str:
    """What the compiled module depends on, hashed: the kernels' source, numba's version (its
    _version.py, read, not imported), numpy's, the interpreter and the platform."""
    h = hashlib.sha256()
    for path in _source_files():
        h.update(path.read_bytes())
    numba_spec = importlib.util.find_spec("numba")
    if numba_spec is not None and numba_spec.origin:
        version = Path(numba_spec.origin).with_name("_version.py")
        h.update(version.read_bytes() if version.exists() else b"?")
    import platform
    h.update(f"{np.__version__} {sys.version} {sys.platform} {platform.machine()}".encode())
    h.update(_cpu())
    return h.hexdigest()[:20]


def _cpu() -> bytes:
    """The processor's model and features (the build compiles for this host's: a cache shared
    by machines of other processors gets a module per processor, not one that crashes)."""
    try:
        with open("/proc/cpuinfo", "rb") as f:
            info = f.read(1 << 16)
    except OSError:
        import platform
        return platform.processor().encode()
    first = info.split(b"\n\n", 1)[0]
    return b"\n".join(line for line in first.splitlines()
                      if line.startswith((b"model name", b"flags", b"vendor_id")))


def _home() -> Path:
    return cache_dir() / f"kernels-{key()}"


SEAL = "seal.json"  # the module's file name, size and sha256, written when its build is done


def _library(home: Path) -> Path | None:
    """The built module's file, if its seal holds (loading a file cut short or damaged would
    not fail cleanly: the process dies of a bus error)."""
    try:
        seal = json.loads((home / SEAL).read_text())
        lib = home / seal["file"]
        data = lib.read_bytes()
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if len(data) != seal.get("size") or hashlib.sha256(data).hexdigest() != seal.get("sha256"):
        return None
    return lib


def _seal(home: Path) -> bool:
    """Seal the module a build left in `home`; False if it left none."""
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        lib = home / (MODULE + suffix)
        if lib.is_file():
            data = lib.read_bytes()
            (home / SEAL).write_text(json.dumps({"file": lib.name, "size": len(data),
                                                 "sha256": hashlib.sha256(data).hexdigest()}))
            return True
    return False


_loaded: dict[str, object] = {}


def loaded():
    """The compiled module for this version of the kernels, or None (not built, turned off,
    or unloadable). Loaded once per process, the first time a kernel is defined."""
    if "module" not in _loaded:
        _loaded["module"] = _load() if enabled() else None
    return _loaded["module"]


def _load(home: Path | None = None):
    """The module of `home` (this version's by default), or None: not built, its seal broken,
    or it does not load."""
    try:
        lib = _library(home or _home())
        if lib is None:
            return None
        loader = importlib.machinery.ExtensionFileLoader(MODULE, str(lib))
        spec = importlib.util.spec_from_file_location(MODULE, lib, loader=loader)
        module = importlib.util.module_from_spec(spec)
        loader.exec_module(module)
    except (ImportError, OSError):
        return None
    return module


def ensure(say=None) -> bool:
    """Build the compiled module if this version has none (once: a build that failed leaves a
    note and is not tried again). `say(line)` tells the user about a build and its failure.
    True if the module is there and loads; the process then uses it, unless a kernel was
    defined before this call (a process keeps the kind it started with)."""
    if not enabled():
        return False
    try:
        key()
    except OSError as e:  # an install without all its files (the key hashes the kernels' source)
        if say:
            say(f"note: cannot read the kernels' source ({describe_os_error(e)}); "
                "numba compiles the kernels instead")
        return False
    try:
        home = _home()
        if _usable(home):
            return True
        failed = home.with_name(home.name + ".failed")
        if failed.exists():
            return False
        home.parent.mkdir(parents=True, exist_ok=True)
        return _build_locked(home, failed, say)
    except OSError as e:
        if say:
            say(f"note: cannot use the kernel cache {cache_dir()} ({os_cause(e)}); "
                "numba compiles the kernels instead")
        return False


def _usable(home: Path) -> bool:
    """The module of `home` loads (and is kept for this process). One that does not (cut
    short, damaged) is removed, to be built again."""
    module = _load(home)
    if module is None:
        if home.exists():
            import shutil
            shutil.rmtree(home, ignore_errors=True)
        return False
    _loaded.setdefault("module", module)
    return True


def _build_locked(home: Path, failed: Path, say) -> bool:
    with open(home.parent / ".lock", "a") as lock:
        try:
            import fcntl
            fcntl.flock(lock, fcntl.LOCK_EX)  # another process's build: wait for it
        except ImportError:  # no flock (Windows): parallel builds each move theirs in whole
            pass
        if _usable(home):
            return True
        if say:
            say("compiling swarmlog's kernels ahead of time, once for this version (20-30 s)...")
        why, lasting = _build(home)
        if why is None:
            _prune(home)
            return _usable(home)
        if lasting:  # a compiler's error, not an interruption or a timeout
            try:
                failed.write_text(why + "\n")
            except OSError:
                pass
        if say:
            again = f" (remove {failed} to try again)" if lasting else ""
            say(f"note: could not compile the kernels ahead of time ({why}); numba compiles "
                f"them as they are used instead{again}")
        return False


STALE_S = 30 * 86400  # other versions' modules (and notes) untouched this long are removed


def _prune(home: Path) -> None:
    """Remove the modules and notes of other versions that no build has touched for STALE_S
    (a cache that would otherwise grow by ~1 MB a version; one still in use is built again)."""
    import shutil
    import time
    for p in home.parent.glob("kernels-*"):
        try:
            if p.name != home.name and time.time() - p.stat().st_mtime > STALE_S:
                shutil.rmtree(p) if p.is_dir() else p.unlink()
        except OSError:
            pass


def _build(home: Path) -> tuple[str | None, bool]:
    """Compile into a new directory beside `home` and move it into place: (None, _), or (why
    not, whether trying again would fail the same way)."""
    import shutil
    tmp = home.with_name(f"{home.name}.build-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    env = {**os.environ, ENV: "off"}
    try:
        done = subprocess.run([sys.executable, "-m", "swarmlog.aot_build", str(tmp)], env=env,
                              capture_output=True, text=True, timeout=BUILD_TIMEOUT_S)
        if done.returncode != 0 or not _seal(tmp):
            lines = (done.stderr or done.stdout or "").strip().splitlines()
            # a signal's end (a negative status) or a full disk (TRANSIENT) is worth trying again
            lasting = done.returncode >= 0 and done.returncode != TRANSIENT
            return (lines[-1] if lines else f"exit status {done.returncode}"), lasting
        os.replace(tmp, home)
        return None, False
    except subprocess.TimeoutExpired:
        return f"not done in {BUILD_TIMEOUT_S} s", False
    except (OSError, subprocess.SubprocessError) as e:
        if _library(home) is not None:  # another build moved its module in first
            return None, False
        return str(e), False
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


# ---------------------------------------------------------------- signatures
_DTYPES = {"i8": "int64", "i4": "int32", "i2": "int16", "u2": "uint16", "u1": "uint8",
           "f8": "float64", "f4": "float32", "b1": "bool"}
_SCALARS = {"i8": (int, np.int64), "f8": (float, np.float64), "b1": (bool, np.bool_)}


def parse(sig: str) -> tuple[tuple, tuple]:
    """`(arg, ...) -> ret` as (args, ret): each a spec, ("scalar", code), ("array", code,
    ndim, contiguous), ("bytes",), ("tuple", specs) or ("none",)."""
    args, arrow, ret = sig.partition("->")
    if not arrow:
        raise ValueError(f"signature {sig!r}: no '->'")
    spec = _spec(args.strip())
    if spec[0] != "tuple":
        raise ValueError(f"signature {sig!r}: the arguments go in parentheses")
    return spec[1], _spec(ret.strip())


def _split(body: str) -> list[str]:
    parts, depth, start = [], 0, 0
    for i, ch in enumerate(body):
        depth += ch in "(["
        depth -= ch in ")]"
        if ch == "," and depth == 0:
            parts.append(body[start:i].strip())
            start = i + 1
    last = body[start:].strip()
    return parts + [last] if last else parts


def _spec(text: str) -> tuple:
    if text.startswith("("):
        if not text.endswith(")"):
            raise ValueError(f"unbalanced {text!r}")
        return ("tuple", tuple(_spec(p) for p in _split(text[1:-1])))
    if text in ("none", "bytes"):
        return (text,)
    code, bracket, dims = text.partition("[")
    if code not in _DTYPES:
        raise ValueError(f"unknown type {text!r}")
    if not bracket:
        if code not in _SCALARS:
            raise ValueError(f"no scalar {code!r}")
        return ("scalar", code)
    axes = [a.strip() for a in dims.rstrip("]").split(",")]
    if any(a not in (":", "::1") for a in axes) or "::1" in axes[:-1]:
        raise ValueError(f"array {text!r}: axes are ':' and a last '::1'")
    return ("array", code, len(axes), axes[-1] == "::1")


def checker(args: tuple):
    """A function telling whether a call's arguments are of these types (as numba would type
    them: exact dtype, dimensions, C-contiguity where declared). Some 0.1 us an argument: a
    call made often binds its code once instead (numba_setup.direct)."""
    preds = tuple(_pred(s) for s in args)
    n = len(preds)

    def check(values) -> bool:
        return len(values) == n and all(p(v) for p, v in zip(preds, values, strict=True))
    return check


def _pred(spec: tuple):
    kind = spec[0]
    if kind == "scalar":
        kinds = _SCALARS[spec[1]]
        return lambda v: type(v) in kinds
    if kind == "array":
        dtype, ndim, contiguous = np.dtype(_DTYPES[spec[1]]), spec[2], spec[3]
        if contiguous:
            return lambda v: (type(v) is np.ndarray and v.ndim == ndim and v.dtype == dtype
                              and v.flags.c_contiguous)
        return lambda v: type(v) is np.ndarray and v.ndim == ndim and v.dtype == dtype
    if kind == "bytes":
        return lambda v: type(v) is bytes
    if kind == "tuple":
        return checker(spec[1])
    raise ValueError(f"no argument of type {kind}")


def numba_type(spec: tuple):
    """The numba type of a spec (for the build)."""
    from numba import types
    kind = spec[0]
    if kind == "none":
        return types.none
    if kind == "bytes":
        return types.Bytes(types.uint8, 1, "C", readonly=True)
    if kind == "tuple":
        return types.Tuple([numba_type(s) for s in spec[1]])
    dtype = getattr(types, "boolean" if spec[1] == "b1" else _DTYPES[spec[1]])
    if kind == "scalar":
        return dtype
    return types.Array(dtype, spec[2], "C" if spec[3] else "A")


def export_name(module: str, name: str, i: int) -> str:
    return f"{module.removeprefix('swarmlog.').replace('.', '_')}__{name}__{i}"
