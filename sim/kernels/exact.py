"""Python's own float arithmetic, compiled (numba), to the bit.

A compiled pass may take over a loop the controller runs in Python only if it computes the same
numbers. `math.hypot` is the one that differs: numba (and numpy) call the C library's hypot,
while CPython 3.11 computes its own, better-rounded norm, and the two disagree in the last
place on about 0.6% of random pairs (measured on a million, at every scale from 1e-3 to 100).
The controller's distances (memory.py `dist`) are CPython's, so a compiled search over them
must be too. tests/test_kernels.py holds `hypot` to math.hypot on random pairs over many
magnitudes. (CPython 3.12 and 3.13 compute their norm another way, with fma; both round
correctly in practice, and they gave the same doubles as this one on 1.5 million random
pairs.)
"""

from __future__ import annotations

import math

from swarmlog.numba_setup import njit

T27 = 134217729.0  # 2**27 + 1: the Veltkamp split of a double into two 26-bit halves


@njit(cache=True, inline="always")
def _split(x):
    t = x * T27
    hi = t - (t - x)
    return hi, x - hi


@njit(cache=True)
def hypot(x, y):
    """math.hypot(x, y) as CPython 3.11 computes it (Modules/mathmodule.c, vector_norm for two
    coordinates): scaled by a power of two, squared exactly through the Veltkamp split, summed
    with three compensation terms, the square root then corrected once."""
    ax, ay = abs(x), abs(y)
    big = ay if ay > ax else ax
    if math.isinf(ax) or math.isinf(ay):
        return math.inf
    if math.isnan(ax) or math.isnan(ay):
        return math.nan
    if big == 0.0:
        return 0.0
    e = math.frexp(big)[1]
    csum, frac1, frac2, frac3 = 1.0, 0.0, 0.0, 0.0
    if e < -1023:  # a subnormal largest coordinate: divided by it instead (never in a world)
        for v in (ax, ay):
            q = v / big
            q = q * q
            old = csum
            csum += q
            frac1 += (old - csum) + q
        return big * math.sqrt(csum - 1.0 + frac1)
    scale = math.ldexp(1.0, -e)
    for v in (ax * scale, ay * scale):
        hi, lo = _split(v)
        q = hi * hi
        old = csum
        csum += q
        frac1 += (old - csum) + q
        q = 2.0 * hi * lo
        old = csum
        csum += q
        frac2 += (old - csum) + q
        frac3 += lo * lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2 + frac3))
    hi, lo = _split(h)
    q = -hi * hi
    old = csum
    csum += q
    frac1 += (old - csum) + q
    q = -2.0 * hi * lo
    old = csum
    csum += q
    frac2 += (old - csum) + q
    q = -lo * lo
    old = csum
    csum += q
    frac3 += (old - csum) + q
    q = csum - 1.0 + (frac1 + frac2 + frac3)
    return (h + q / (2.0 * h)) / scale
