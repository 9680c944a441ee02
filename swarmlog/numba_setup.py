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

