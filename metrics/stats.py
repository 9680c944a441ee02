"""Statistics at the right unit: runs, not robots, are the replicates.

Robots in one run share a world, a seed and each other; pooling them as independent samples
makes a 1% shift look significant (3,960 robots a side on the thesis grid). So a robot metric is
first reduced to one value per run, the **median over the run's robots**, and groups of runs
are compared: two-sided Mann-Whitney U (two groups) or Kruskal-Wallis (more). The effect is the
Hodges-Lehmann shift (the median of all pairwise differences between two groups' runs) of the
highest-median group over the lowest, with its distribution-free 95% interval (Moses: order
statistics of the pairwise differences at the Mann-Whitney critical value; exact in the
normal approximation, no resampling, so the same files always give the same interval and
540 runs cost milliseconds). When the interval spans zero the verdict is "no difference
found". p-values of the metrics compared together are
corrected by Holm's step-down method (`p_holm`).
"""

from __future__ import annotations

import numpy as np
from scipy import stats

ALPHA = 0.05


def rank_test(samples: list[np.ndarray]) -> tuple[str, float | None]:
    samples = [s for s in samples if len(s)]
    if len(samples) < 2:
        return "none", None
    pooled = np.concatenate(samples)
    if np.all(pooled == pooled[0]):
        return ("mann-whitney-u" if len(samples) == 2 else "kruskal-wallis"), 1.0
    if len(samples) == 2:
        return "mann-whitney-u", float(stats.mannwhitneyu(samples[0], samples[1],
                                                          alternative="two-sided").pvalue)
    return "kruskal-wallis", float(stats.kruskal(*samples).pvalue)


def hodges_lehmann(a: np.ndarray, b: np.ndarray) -> float:
    """Median of all pairwise differences b - a: how far b lies above a."""
    return float(np.median(np.subtract.outer(b, a)))


def shift_interval(a: np.ndarray, b: np.ndarray, level: float = 0.95) -> tuple[float, float, float]:
    """(Hodges-Lehmann shift of b over a, lower and upper bound of its `level` interval);
    the bounds are infinite when the groups are too small for the interval to exist."""
    if not len(a) or not len(b):
        return np.nan, np.nan, np.nan
    d = np.sort(np.subtract.outer(b, a).ravel())
    na, nb, n = len(a), len(b), len(a) * len(b)
    z = stats.norm.ppf(0.5 + level / 2)
    k = int(np.floor(n / 2 - z * np.sqrt(na * nb * (na + nb + 1) / 12)))
    shift = float(np.median(d))
    if k < 1:
        return shift, -np.inf, np.inf
    return shift, float(d[k - 1]), float(d[n - k])


def holm(pvalues: list[float | None]) -> list[float | None]:
    """Holm-Bonferroni adjusted p-values (None stays None)."""
    idx = [i for i, p in enumerate(pvalues) if p is not None]
    order = sorted(idx, key=lambda i: pvalues[i])
    m = len(order)
    out: list[float | None] = list(pvalues)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * pvalues[i]))
        out[i] = running
    return out


def verdict(lo: float, hi: float) -> str:
    if np.isnan(lo) or np.isnan(hi):
        return "no test"
    return "no difference found" if lo <= 0.0 <= hi else "difference"
