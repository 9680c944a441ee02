"""The reproduction study's outcome rule (metrics/findings.py) on constructed groups of runs:
a clear rise, a clear fall, no difference, a marginal change, a level claim; and the whole
table on a constructed grid where a finding's direction is planted."""

import itertools

import numpy as np
import polars as pl
import pytest

from swarmlog.metrics import stats
from swarmlog.metrics.api import Measured
from swarmlog.metrics.findings import FINDINGS, MARGINAL, OUTCOMES, counts, evaluate, outcome

RNG = np.random.default_rng(7)


def _groups(*centres, spread=1.0, n=10):
    return [np.sort(c + spread * RNG.standard_normal(n)) for c in centres]


def _judge(kind, groups, **kw):
    _, p = stats.rank_test(groups)
    return outcome(kind, groups, p, **kw)["outcome"]


def test_a_clear_rise():
    g = _groups(10.0, 15.0, 20.0)
    assert _judge("rise", g) == "reproduced"
    assert _judge("fall", g) == "opposite"


def test_a_clear_fall():
    g = _groups(20.0, 10.0)
    assert _judge("fall", g) == "reproduced"
    assert _judge("rise", g) == "opposite"


def test_no_difference():
    g = _groups(100.0, 100.0, spread=1.0)
    assert _judge("none", g) == "reproduced"  # the interval lies within +-10% of 100
    # a claimed direction that the data does not show is not reproduced or partly, never opposite
    assert _judge("rise", g) in ("partly", "not reproduced")
    # no difference found, but the runs are too spread to call it none
    wide = _groups(100.0, 100.0, spread=40.0)
    assert _judge("none", wide) == "partly"
    # a clear difference
    assert _judge("none", _groups(100.0, 150.0)) == "not reproduced"


def test_a_marginal_change():
    small = _groups(100.0, 97.0, spread=0.5)  # 3% down, significant
    assert _judge("marginal_fall", small) == "reproduced"
    big = _groups(100.0, 60.0, spread=0.5)  # 40% down: more than marginal
    assert _judge("marginal_fall", big) == "partly"
    assert _judge("marginal_rise", big) == "opposite"
    assert MARGINAL == pytest.approx(0.10)


def test_a_level_claim():
    above = [np.full(10, 0.7) + 0.01 * RNG.standard_normal(10), np.full(10, 0.5)]
    assert _judge("above", above, level=0, bound=0.5) == "reproduced"
    below = [np.full(10, 0.3) + 0.01 * RNG.standard_normal(10)]
    assert _judge("above", below, level=0, bound=0.5) == "opposite"
    assert _judge("below", below, level=0, bound=0.5) == "reproduced"


def test_a_larger_p_never_makes_an_outcome_stronger():
    g = _groups(10.0, 12.0)
    strong = outcome("rise", g, 0.001)["outcome"]
    weak = outcome("rise", g, 0.5)["outcome"]
    assert (strong, weak) == ("reproduced", "partly")


def _grid(plant: float) -> Measured:
    """The thesis grid's 54 settings x 10 seeds, a robot each; distance falls with N (4.6) by
    `plant` per level; every other metric is noise."""
    levels = {"energy.level": ["emin", "2emin", "emax"], "task.timeout": ["tmin", "2tmin", "tmax"],
              "robots.count": ["10", "14", "20"], "task.strategy": ["0", "1"]}
    runs, robots = [], []
    for i, (e, t, n, s, seed) in enumerate(itertools.product(*levels.values(), range(10))):
        cfg = {"cfg:energy.level": e, "cfg:task.timeout": t, "cfg:robots.count": n,
               "cfg:task.strategy": s}
        path = f"r{i}.mcap"
        runs.append({"path": path, "seed": seed, "relayer_share": float(RNG.uniform(0.2, 0.4)), **cfg})
        robots.append({"path": path, **cfg, "recharges": int(RNG.integers(0, 3)),
                       "distance": 100.0 - plant * levels["robots.count"].index(n) + RNG.normal(0, 1),
                       **{k: float(RNG.uniform(0, 0.2)) for k in
                          ("frac_idle", "frac_recharge", "frac_deposition")}})
    return Measured(pl.DataFrame(robots), pl.DataFrame(runs), [], [], None)


def test_the_table_follows_what_the_runs_show():
    row = next(i for i, f in enumerate(FINDINGS) if f.figure == "4.6")
    falls = evaluate(_grid(plant=20.0))
    rises = evaluate(_grid(plant=-20.0))
    assert falls["outcome"][row] == "reproduced"
    assert rises["outcome"][row] == "opposite"
    assert falls.height == len(FINDINGS) + 1  # and the best-setting row
    assert sum(counts(falls).values()) == falls.height
    assert set(falls["outcome"]) <= set(OUTCOMES)
    # relayers at a third of the deposits: "relayers deposit most" is opposite
    dominate = next(i for i, f in enumerate(FINDINGS) if f.kind == "above" and f.figure == "4.12")
    assert falls["outcome"][dominate] == "opposite"


def test_variants_are_judged_apart_never_pooled():
    from swarmlog.metrics.report_findings import findings_sections
    a, b = _grid(plant=20.0), _grid(plant=-20.0)
    tag = lambda m, v: Measured(m.robots.with_columns(pl.col("path") + v),  # noqa: E731
                                m.runs.with_columns(pl.col("path") + v, pl.lit(v).alias("cfg:task.answer")),
                                [], [], None)
    both = Measured(pl.concat([tag(a, "one").robots, tag(b, "every").robots]),
                    pl.concat([tag(a, "one").runs, tag(b, "every").runs]), [], [], None)
    tables = [blk.df for blk in findings_sections(both) if blk.kind == "table"]
    assert len(tables) == 1 and {"task.answer=one", "task.answer=every"} <= set(tables[0].columns)
    row = next(i for i, f in enumerate(FINDINGS) if f.figure == "4.6")
    assert tables[0]["task.answer=one"][row] == "reproduced"
    assert tables[0]["task.answer=every"][row] == "opposite"
    # one grid alone: the pooled table, no variant columns
    alone = [blk.df for blk in findings_sections(a) if blk.kind == "table"]
    assert len(alone) == 1 and "outcome" in alone[0].columns


def test_settings_that_tie_share_the_best_settings_rank_whatever_the_row_order():
    # every setting scores the same: the thesis's best ties for first, and the best named is
    # the first in level order, however the runs happen to be ordered (polars groups in no
    # fixed order)
    m = _grid(plant=0.0)
    flat = {"relayer_share": 0.3, "distance": 100.0, "recharges": 1, "frac_idle": 0.1,
            "frac_recharge": 0.1, "frac_deposition": 0.1}
    runs = m.runs.with_columns(pl.lit(flat["relayer_share"]).alias("relayer_share"))
    robots = m.robots.with_columns(**{k: pl.lit(v) for k, v in flat.items() if k in m.robots.columns})
    rows = []
    for seed in range(4):
        shuffled = Measured(robots.sample(fraction=1.0, shuffle=True, seed=seed),
                            runs.sample(fraction=1.0, shuffle=True, seed=seed), [], [], None)
        rows.append(evaluate(shuffled).row(-1, named=True))
    assert {r["medians"] for r in rows} == {"its rank 1 of 54; best here: E=emin, T=tmin, N=10, S=0"}
    assert {r["outcome"] for r in rows} == {"reproduced"}


def test_a_setting_without_every_criterion_ranks_after_the_scored_ones():
    # a setting whose runs leave relayer_share undefined (an incomplete run alone, no deposit)
    # has no score: it ranks after every scored setting instead of failing the comparison
    m = _grid(plant=0.0)
    flat = {"distance": 100.0, "recharges": 1, "frac_idle": 0.1, "frac_recharge": 0.1,
            "frac_deposition": 0.1}
    robots = m.robots.with_columns(**{k: pl.lit(v) for k, v in flat.items()})
    unscored = (pl.col("cfg:energy.level") == "emin") & (pl.col("cfg:robots.count") == "10")
    runs = m.runs.with_columns(relayer_share=pl.when(unscored).then(None).otherwise(0.3))
    row = evaluate(Measured(robots, runs, [], [], None)).row(-1, named=True)
    # the thesis's best (2emin, 2tmin, 20, 1) still ties for first among the 48 scored
    assert row["medians"] == "its rank 1 of 54; best here: E=emin, T=tmin, N=14, S=0"
    everything = runs.with_columns(relayer_share=pl.lit(None, pl.Float64))
    row = evaluate(Measured(robots, everything, [], [], None)).row(-1, named=True)
    assert row["outcome"] == "not reproduced" and row["medians"] == "no setting has all four criteria"


def test_the_level_tests_p_is_scipys_wilcoxon():
    """stats.signed_rank_p hands scipy's permutation test (n <= 13 with ties) the statistic of
    every sign flip at once: its p must be wilcoxon's own, ties, no ties and large n alike."""
    from scipy.stats import wilcoxon
    rng = np.random.default_rng(7)
    seen = set()
    for trial in range(36):  # scipy's own takes ~0.3 s a test with ties at n <= 13
        n = int(rng.integers(1, 18))
        d = rng.integers(-4, 5, n) * 0.25  # half-steps and quarter-steps: many ties
        if trial % 3 == 0:
            d = d + rng.normal(0, 1, n)  # no ties
        d = d[d != 0]
        if not len(d):
            continue
        tied = len(np.unique(np.abs(d))) < len(d)
        seen.add((len(d) <= 13, tied))
        assert stats.signed_rank_p(d) == float(wilcoxon(d).pvalue)
    assert seen == {(True, True), (True, False), (False, True), (False, False)}
