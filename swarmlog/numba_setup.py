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

`direct` hands out a kernel's compiled code for one set of argument types, and `bind` keeps it
on the object that calls it, for the calls a tick makes with the same types every time.
"""

from __future__ import annotations

import os
import sys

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


def njit(*args, **kwargs):
    """numba.njit, after `prepare()`: every swarmlog kernel is defined through it, so no compiled
    call of ours can come before the probe is turned off."""
    prepare()
    from numba import njit as _njit
    return _njit(*args, **kwargs)


def direct(kernel, args: tuple):
    """The compiled code of `kernel` (a dispatcher made by `njit`) for the types of `args`
    (loaded from numba's cache, or compiled), called as `kernel` is, without the dispatcher.
    The dispatcher works out the types of every argument of every call to pick the compiled
    version: ~22 ns an argument and ~110 a call, 6 us of a 65 us tick at N = 20 over a tick's
    kernels (steering alone has 28 arguments). The code it returns reads its arguments as
    those types, unchecked: call it only with arguments of the same types as `args` (the same
    arrays, or arrays of the same dtype, dimensions and layout; scalars of the same kind).
    The engine binds each kernel so at its first call in a run, from that call's arguments."""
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
