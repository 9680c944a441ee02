"""Statistics at the right unit: runs, not robots, are the replicates.

Robots in one run share a world, a seed and each other; pooling them as independent samples
makes a 1% shift look significant (3,960 robots a side on the thesis grid). So a robot metric is
first reduced to one value per run, the **median over the run's robots**, and groups of runs
are compared: two-sided Mann-Whitney U (two groups) or Kruskal-Wallis (more). The effect is the
Hodges-Lehmann shift (the median of all pairwise differences between two groups' runs) of the
**last group over the first** in level order (SHIFT_CONVENTION: positive = the metric is higher
in the last group), with its distribution-free 95% interval (Moses: order statistics of the
pairwise differences at the Mann-Whitney critical value; exact in the normal approximation, no
resampling, so the same files always give the same interval and 540 runs cost milliseconds).
The verdict reads the interval: "higher" or "lower" (in the last group) when it excludes zero,
"no difference found" when it spans zero, and "too few runs for an interval" when the groups
are too small for a 95% interval to exist (fewer than 4 runs a side for two groups).
p-values of the metrics compared together are corrected by Holm's step-down method (`p_holm`),
and a direction whose test does not stay below ALPHA after the correction is said so ("higher,
not significant after Holm"): the interval is one comparison's (and, over more than two groups,
the first and last alone), the corrected p the test's over every metric compared together.
"""

from __future__ import annotations

import numpy as np

ALPHA = 0.05


def _scipy_stats():
    """scipy.stats, imported where a statistic is first computed, not with this module: the
    processes that only measure recordings (a report's workers) import it through
    swarmlog.metrics, and never use it (0.8 s of a worker's 1.2 s start)."""
    from scipy import stats
    return stats


def rank_test(samples: list[np.ndarray]) -> tuple[str, float | None]:
    stats = _scipy_stats()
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


def shift_interval(a: np.ndarray, b: np.ndarray, level: float = 0.95) -> tuple[float, float, float]:
    """(Hodges-Lehmann shift of b over a: the median of all pairwise differences b - a, lower
    and upper bound of its `level` interval); the bounds are NaN when the groups are too small
    for the interval to exist."""
    if not len(a) or not len(b):
        return np.nan, np.nan, np.nan
    stats = _scipy_stats()
    d = np.sort(np.subtract.outer(b, a).ravel())
    na, nb, n = len(a), len(b), len(a) * len(b)
    z = stats.norm.ppf(0.5 + level / 2)
    k = int(np.floor(n / 2 - z * np.sqrt(na * nb * (na + nb + 1) / 12)))
    shift = float(np.median(d))
    if k < 1:
        return shift, np.nan, np.nan
    return shift, float(d[k - 1]), float(d[n - k])


def signed_rank_p(d: np.ndarray) -> float:
    """The two-sided Wilcoxon signed-rank p of `d` (no zeros), as `scipy.stats.wilcoxon(d)`
    gives it. For n <= 13 with ties scipy takes every one of the 2^n sign flips through a
    permutation test whose statistic it computes once a flip, in Python (0.5 s a test); here
    the same test is handed the statistic for all flips at once. Otherwise scipy's own."""
    stats = _scipy_stats()
    a = np.abs(d)
    if len(d) > 13 or len(np.unique(a)) == len(a):
        return float(stats.wilcoxon(d).pvalue)  # exact (no ties) or asymptotic: fast already
    ranks = stats.rankdata(a)  # a flip changes signs, never |d|: the ranks are the data's

    def r_plus(x, axis):  # the sum of the positive values' ranks, per flip
        return np.sum((x > 0) * ranks, axis=axis)
    return float(stats.permutation_test((d,), r_plus, permutation_type="samples",
                                        vectorized=True, alternative="two-sided").pvalue)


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


SHIFT_CONVENTION = "shift = last group - first group (Hodges-Lehmann over runs, 95% interval)"
TOO_FEW = "too few runs for an interval"
NO_DIFFERENCE = "no difference found"
NOT_AFTER_HOLM = "not significant after Holm"


def verdict(shift: float, lo: float, hi: float, p_holm: float | None = None) -> str:
    """What the interval of the shift (last group over first) says, in words; given the test's
    Holm-corrected p, a direction the corrected test does not carry (p_holm >= ALPHA) is
    "higher, not significant after Holm" (or "lower, ...")."""
    if np.isnan(shift):
        return "no test"
    if np.isnan(lo) or np.isnan(hi):
        return TOO_FEW
    if lo <= 0.0 <= hi:
        return NO_DIFFERENCE
    word = "higher" if lo > 0 else "lower"
    if p_holm is not None and not p_holm < ALPHA:
        return f"{word}, {NOT_AFTER_HOLM}"
    return word
