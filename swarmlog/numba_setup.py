"""numba's first compiled call, made cheaper for a process that runs only swarmlog's kernels.

The first call of any compiled function (a cache load included) imports numba's array library,
which looks for BLAS by importing scipy.linalg: 0.17 s of a 0.3 s first tick on the 2-core
machine, and a third of what `swarmlog record` spends before its first tick. No kernel of
swarmlog's uses BLAS (no dot product, no linear algebra). The CLI sets SWARMLOG_NUMBA_BLAS=off
(a user may set it to on), its spawned sweep workers inherit it, and every kernel of swarmlog's
is compiled through this module's `njit`, which calls `prepare()` first: numba's array library
is then loaded with scipy.linalg hidden, numba notes "no BLAS" and the import is skipped. scipy is still there for whatever
needs it later (metrics' rank tests import it as usual). A program that imports swarmlog as a
library keeps numba as it is unless it sets the variable itself.

Where aot.py's module of kernels compiled ahead of time is there, `njit` hands out those
instead, and numba is not imported at all unless a kernel is wanted that the module lacks.

`direct` hands out a kernel's compiled code for one set of argument types, and `bind` keeps it
on the object that calls it, for the calls a tick makes with the same types every time.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from dataclasses import dataclass

ENV = "SWARMLOG_NUMBA_BLAS"


def prepare() -> None:
    """Load numba's array library without its BLAS probe, when ENV says off (idempotent)."""
    if os.environ.get(ENV, "on") != "off" or "numba.np.arraymath" in sys.modules \
            or "scipy.linalg" in sys.modules:  # loaded already, or nothing left to save
        return
    sys.modules["scipy.linalg"] = None  # type: ignore[assignment]  # import fails: no BLAS
    try:
        import numba.np.arraymath  # noqa: F401
    finally:
        del sys.modules["scipy.linalg"]


@dataclass
class Kernel:
    """One kernel as defined: where, its Python function, numba's options, the versions
    compiled ahead of time (aot.py's signatures), and its numba dispatcher once made."""

    module: str
    name: str
    fn: Callable
    options: dict
    aot: tuple[str, ...]
    dispatcher: object = None

    def jit(self):
        if self.dispatcher is None:
            prepare()
            from numba import njit as _njit
            self.dispatcher = _njit(**self.options)(self.fn)
        return self.dispatcher


REGISTRY: list[Kernel] = []  # every kernel defined through `njit`, in order


def njit(*, aot: str | tuple[str, ...] = (), **options):
    """numba.njit (with `prepare()` first), as a decorator with options only. `aot`: the
    signatures of the versions compiled ahead of time (aot.py), for a kernel called from
    Python. Where aot.py's compiled module is loaded, a kernel with them is a `Compiled`, one
    without a `Pending`, and numba is not imported until something needs it (`to_jit`); else
    the kernel is numba's dispatcher, as it always was."""
    def define(fn):
        k = Kernel(fn.__module__, fn.__name__, fn, options, (aot,) if isinstance(aot, str) else aot)
        REGISTRY.append(k)
        from swarmlog import aot as ahead
        lib = ahead.loaded()
        if lib is None or _switched:
            return k.jit()
        if not k.aot:
            return Pending(k)
        codes = tuple(getattr(lib, ahead.export_name(k.module, k.name, i), None)
                      for i in range(len(k.aot)))
        return Pending(k) if None in codes else Compiled(k, codes)
    return define


class Compiled:
    """A kernel's versions compiled ahead of time. A call is checked against their types
    (aot.checker) and goes to the first that fits; one that fits none goes to numba."""

    __slots__ = ("kernel", "codes", "checks", "__wrapped__")

    def __init__(self, kernel: Kernel, codes: tuple):
        from swarmlog import aot as ahead
        self.kernel, self.codes = kernel, codes
        self.checks = tuple(ahead.checker(ahead.parse(s)[0]) for s in kernel.aot)
        self.__wrapped__ = kernel.fn

    def code_for(self, args: tuple):
        """The compiled code these arguments fit, or None."""
        for code, check in zip(self.codes, self.checks, strict=True):
            if check(args):
                return code
        return None

    def __call__(self, *args):
        code = self.code_for(args)
        if code is None:
            return to_jit(self)(*args)
        return code(*args)


class Pending:
    """A kernel the compiled module lacks (called only from other kernels, as a rule): numba
    is brought in at its first call from Python (`to_jit`)."""

    __slots__ = ("kernel", "__wrapped__")

    def __init__(self, kernel: Kernel):
        self.kernel, self.__wrapped__ = kernel, kernel.fn

    def __call__(self, *args):
        return to_jit(self)(*args)

    def __getattr__(self, name):  # a dispatcher's attribute (py_func, signatures, ...)
        return getattr(to_jit(self), name)


_switched = False


def to_jit(kernel):
    """`kernel`'s numba dispatcher. The first call makes every kernel's and puts them in place
    of the Compiled and Pending ones in every swarmlog module's globals, since numba compiles
    a kernel's calls to others by what its globals hold. Code that kept a Compiled kernel goes
    on calling its compiled versions."""
    global _switched
    if not _switched:
        _switched = True
        for k in REGISTRY:
            k.jit()
        for mod in list(sys.modules.values()):
            if not getattr(mod, "__name__", "").startswith("swarmlog"):
                continue
            for name, value in list(vars(mod).items()):
                if isinstance(value, (Compiled, Pending)):
                    setattr(mod, name, value.kernel.dispatcher)
    return kernel.kernel.jit() if isinstance(kernel, (Compiled, Pending)) else kernel


def direct(kernel, args: tuple):
    """The compiled code of `kernel` for the types of `args`, called as `kernel` is, without
    the dispatcher: a Compiled kernel's version for them (checked here, once), else numba's
    (loaded from its cache, or compiled). numba's dispatcher works out the types of every
    argument of every call to pick the compiled version: ~22 ns an argument and ~110 a call,
    6 us of a 65 us tick at N = 20 over a tick's kernels (steering alone has 28 arguments).
    The code it returns reads its arguments as those types, unchecked: call it only with
    arguments of the same types as `args` (the same arrays, or arrays of the same dtype,
    dimensions and layout; scalars of the same kind). The engine binds each kernel so at its
    first call in a run, from that call's arguments."""
    if isinstance(kernel, Compiled):
        code = kernel.code_for(args)
        if code is not None:
            return code
    if isinstance(kernel, (Compiled, Pending)):
        kernel = to_jit(kernel)
    from numba import typeof
    return kernel.compile(tuple(typeof(a) for a in args))


def bind(owner, slot: str, kernel, args: tuple):
    """`direct(kernel, args)`, kept as `owner.slot` for the calls after this first one. The
    per-tick callers (the engine, its progress monitor, the radio) write
    `(self._k or bind(self, "_k", kernel, a))(*a)`, their slots None until the first call,
    and make every call with arguments of the first call's types (see `direct`)."""
    fn = direct(kernel, args)
    setattr(owner, slot, fn)
    return fn
