"""The thesis's findings (its section 4.3), each tested on the recordings by one rule.

Every verdict and direction bullet the thesis states for figures 4.4-4.19, and its best-setting
conclusion, is a `Finding`: the slice it holds (the thesis's parameter tables), the claim in a
few words, the metric that measures it, and the kind of claim. `judge` decides every outcome by
one rule (OUTCOME_RULE, also printed in the report), from the test over runs (a robot metric:
each run's median over its robots; for a count of a few, recharges, its mean) of the first
level against the last:

- a rise or a fall: reproduced when the shift is in the claimed direction with its 95% interval
  excluding zero and p (Holm, over all findings) < 0.05; opposite when the same holds the other
  way; partly when only the point estimate goes the claimed way; else not reproduced;
- a marginal rise or fall ("marginally decreases"): reproduced when the point estimate goes the
  claimed way and is no larger than MARGINAL of the first level's median (it may or may not be
  significant); partly when it goes the claimed way but by more; opposite when it is a
  significant change the other way; else not reproduced;
- no impact: reproduced when the 95% interval lies within +-MARGINAL of the first level's
  median; not reproduced when the difference is significant; partly otherwise (no difference
  found, but the interval is too wide to call it none);
- a level ("relayers dominate": a share above a bound): reproduced when the runs' median is
  beyond the bound and a one-sample Wilcoxon test over runs says so (p < 0.05); opposite when
  it is significantly on the other side; partly when only the median is beyond it; else not.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import polars as pl

from swarmlog.levels import GRID_PARAMS
from swarmlog.metrics import stats
from swarmlog.metrics.api import Measured
from swarmlog.metrics.compare import finite, level_key, per_run

MEAN_OVER_ROBOTS = ("recharges",)  # counts of a few: a run's median over robots cannot move
MARGINAL = 0.10  # a "marginal" change, and the band of "no impact": 10% of the first level's median
OUTCOMES = ("reproduced", "partly", "not reproduced", "opposite")
OUTCOME_RULE = (
    "One rule decides every outcome, from the test over runs (a robot metric: each run's median "
    "over its robots, its mean for a count of a few such as recharges) of the first level against the last: the Hodges-Lehmann shift of the last "
    "level over the first with its 95% interval, and the Mann-Whitney / Kruskal-Wallis p "
    "Holm-corrected over all the findings. A rise or a fall is reproduced when the shift goes the "
    "claimed way with its interval excluding zero and p < 0.05, opposite when that holds the other "
    "way, partly when only the point estimate goes the claimed way, and not reproduced otherwise. "
    f"A marginal change is reproduced when the point estimate goes the claimed way by at most "
    f"{MARGINAL:.0%} of the first level's median, partly when it goes that way by more, opposite "
    "when it is a significant change the other way. No impact is reproduced when the interval "
    f"lies within +-{MARGINAL:.0%} of the first level's median, not reproduced when the difference "
    "is significant, partly otherwise (none found, but the interval is too wide to call it none). "
    "A level (a share above or below a bound) is reproduced when the runs' median is beyond the "
    "bound and a one-sample Wilcoxon test over the runs says so (p < 0.05), opposite when it is "
    "significantly on the other side, partly when only the median is beyond it.")


@dataclass(frozen=True)
class Finding:
    figure: str  # thesis figure (or section)
    claim: str  # the thesis's claim, in a few words
    metric: str  # a column of the runs or robots table, or a derived one (DERIVED)
    scope: str  # run / robot
    varied: str  # T / E / N / S; "" for a claim about one setting
    held: dict = field(default_factory=dict)  # the other parameters (the thesis's table)
    kind: str = "fall"  # rise / fall / marginal_rise / marginal_fall / none / above / below
    level: str = ""  # for a level claim: the level it is about
    bound: float = 0.5


SLICES = {  # the thesis's parameter tables 4.2-4.17: (varied) -> held, per metric group
    "4.4": ("T", {"E": "emin", "N": "20", "S": "1"}), "4.5": ("E", {"T": "tmin", "N": "14", "S": "0"}),
    "4.6": ("N", {"E": "2emin", "T": "2tmin", "S": "0"}), "4.7": ("S", {"E": "emin", "T": "tmin", "N": "10"}),
    "4.8": ("T", {"E": "emin", "N": "10", "S": "0"}), "4.9": ("E", {"T": "2tmin", "N": "20", "S": "0"}),
    "4.10": ("N", {"E": "emax", "T": "tmax", "S": "1"}), "4.11": ("S", {"E": "emin", "T": "tmin", "N": "14"}),
    "4.12": ("T", {"E": "emin", "N": "14", "S": "1"}), "4.13": ("E", {"T": "2tmin", "N": "14", "S": "0"}),
    "4.14": ("N", {"E": "emax", "T": "tmax", "S": "1"}), "4.15": ("S", {"E": "2emin", "T": "2tmin", "N": "10"}),
    "4.16": ("T", {"E": "2emin", "N": "14", "S": "0"}), "4.17": ("E", {"T": "2tmin", "N": "14", "S": "0"}),
    "4.18": ("N", {"E": "emax", "T": "tmax", "S": "1"}), "4.19": ("S", {"E": "2emin", "T": "tmax", "N": "20"}),
}


def _f(fig: str, claim: str, metric: str, scope: str, kind: str, level: str = "", bound: float = 0.5):
    varied, held = SLICES[fig]
    return Finding(fig, claim, metric, scope, varied, held, kind, level, bound)


FINDINGS = (
    _f("4.4", "timeout does not impact the distance per robot", "distance", "robot", "none"),
    _f("4.5", "more energy marginally decreases the distance per robot", "distance", "robot", "marginal_fall"),
    _f("4.6", "newly added robots cover less distance", "distance", "robot", "fall"),
    _f("4.7", "strategy 1 (nearest) covers less distance", "distance", "robot", "fall"),
    _f("4.7", "strategy 1's distances are more uniform", "distance_iqr", "run", "fall"),
    _f("4.8", "idle time rises with the timeout", "frac_idle", "robot", "rise"),
    _f("4.8", "deposition time falls with the timeout", "frac_deposition", "robot", "fall"),
    _f("4.8", "recharge time falls with the timeout", "frac_recharge", "robot", "fall"),
    _f("4.9", "recharge time falls with more energy", "frac_recharge", "robot", "fall"),
    _f("4.10", "deposition time marginally falls with more robots", "frac_deposition", "robot", "marginal_fall"),
    _f("4.11", "idle time is higher with strategy 1", "frac_idle", "robot", "rise"),
    _f("4.11", "recharge time is lower with strategy 1", "frac_recharge", "robot", "fall"),
    _f("4.11", "deposition time is lower with strategy 1", "frac_deposition", "robot", "fall"),
    _f("4.12", "at the lowest timeout relayers deposit most of the data", "relayer_share", "run", "above", "tmin"),
    _f("4.12", "with more timeout the relayers' share falls (to an even split)", "relayer_share", "run", "fall"),
    _f("4.13", "under the hard energy limit relayers deposit most of the data", "relayer_share", "run", "above", "emin"),
    _f("4.13", "with more energy the relayers' share falls (to an even split)", "relayer_share", "run", "fall"),
    _f("4.14", "the number of robots does not change the split by role", "relayer_share", "run", "none"),
    _f("4.15", "with strategy 0 relayers deposit less than gatherers", "relayer_share", "run", "below", "0"),
    _f("4.15", "strategy 1 gives relayers the larger share", "relayer_share", "run", "rise"),
    _f("4.16", "more timeout, fewer recharges per robot", "recharges", "robot", "fall"),
    _f("4.17", "more energy, fewer recharges per robot", "recharges", "robot", "fall"),
    _f("4.17", "at E_max most robots still recharge (10 of 14)", "share_recharged", "run", "above", "emax"),
    _f("4.18", "more robots, fewer recharges per robot", "recharges", "robot", "fall"),
    _f("4.19", "strategy 1 slightly fewer recharges per robot", "recharges", "robot", "marginal_fall"),
)
BEST = {"E": "2emin", "T": "2tmin", "N": "20", "S": "1"}  # thesis table 4.18
BEST_CLAIM = "the best setting is E=2emin, T=2tmin, N=20, S=1 (table 4.18)"


def derived_runs(m: Measured) -> pl.DataFrame:
    """The runs table with the per-run metrics a finding needs that `metrics` does not give:
    the IQR of the distance over a run's robots, the share of its robots that recharged."""
    per = m.robots.group_by("path").agg(
        (pl.col("distance").quantile(0.75) - pl.col("distance").quantile(0.25)).alias("distance_iqr"),
        (pl.col("recharges") > 0).mean().alias("share_recharged"),
        (pl.col("frac_idle") + pl.col("frac_recharge")).median().alias("idle_recharge"))
    return m.runs.join(per, on="path", how="left")


def _values(frame: pl.DataFrame, metric: str, scope: str, key: str, levels: list[str]) -> list[np.ndarray]:
    """One value per run and level (a robot metric: the run's median over its robots, its mean
    for a count of a few), as `compare` tests them."""
    col = f"cfg:{key}"
    if scope == "robot":
        return per_run(frame, metric, levels, column=col, mean=metric in MEAN_OVER_ROBOTS)
    return [np.sort(finite(frame.filter(pl.col(col) == v), metric)) for v in levels]


def judge(kind: str, shift: float, lo: float, hi: float, p: float | None, base: float,
          level_median: float = np.nan, level_p: float = np.nan, bound: float = 0.5) -> str:
    """The outcome of one finding by OUTCOME_RULE."""
    sig = p is not None and np.isfinite(p) and p < stats.ALPHA
    if kind in ("above", "below"):
        sign = 1 if kind == "above" else -1
        beyond = sign * (level_median - bound) > 0
        if not np.isfinite(level_median):
            return "not reproduced"
        if beyond:
            return "reproduced" if level_p < stats.ALPHA else "partly"
        return "opposite" if level_p < stats.ALPHA and level_median != bound else "not reproduced"
    band = MARGINAL * abs(base) if np.isfinite(base) and base != 0 else MARGINAL
    if kind == "none":
        if sig and np.isfinite(lo) and (lo > 0 or hi < 0):
            return "not reproduced"
        if np.isfinite(lo) and -band <= lo and hi <= band:
            return "reproduced"
        return "partly"
    sign = 1 if kind.endswith("rise") else -1
    if not np.isfinite(shift):
        return "not reproduced"
    claimed = sign * shift > 0
    excl = np.isfinite(lo) and (lo > 0 or hi < 0)
    if kind.startswith("marginal"):
        if claimed:
            return "reproduced" if abs(shift) <= band else "partly"
        return "opposite" if sig and excl else "not reproduced"
    if claimed:
        return "reproduced" if sig and excl else "partly"
    return "opposite" if sig and excl else "not reproduced"


def _level_test(values: np.ndarray, bound: float) -> tuple[float, float]:
    """(median over the runs, the one-sample Wilcoxon p of their difference from the bound)."""
    if not len(values):
        return np.nan, np.nan
    d = values - bound
    med = float(np.median(values))
    if np.all(d == 0):
        return med, 1.0
    return med, stats.signed_rank_p(d[d != 0])


def outcome(kind: str, groups: list[np.ndarray], p: float | None, level: int | None = None,
            bound: float = 0.5) -> dict:
    """The shift of the last group over the first with its interval, the level test when the
    claim is about one level (`level`: its index), and the outcome by OUTCOME_RULE given the
    (corrected) p of the test over the groups."""
    shift, lo, hi = stats.shift_interval(groups[0], groups[-1]) if len(groups) >= 2 else (np.nan,) * 3
    base = float(np.median(groups[0])) if groups and len(groups[0]) else np.nan
    lmed, lp = _level_test(groups[level], bound) if level is not None else (np.nan, np.nan)
    return {"shift": shift, "ci_low": lo, "ci_high": hi, "base": base, "level_median": lmed,
            "level_p": lp, "outcome": judge(kind, shift, lo, hi, p, base, lmed, lp, bound)}


def evaluate(m: Measured) -> pl.DataFrame:
    """A row per finding: figure, slice, claim, medians over runs per level, the test, the
    shift with its interval, and the outcome; Holm over all findings' p."""
    runs = derived_runs(m)
    rows, groups = [], []
    for f in FINDINGS:
        key = GRID_PARAMS[f.varied]
        frame = m.robots if f.scope == "robot" else runs
        for k, v in f.held.items():
            frame = frame.filter(pl.col(f"cfg:{GRID_PARAMS[k]}") == v)
        lv = sorted(set(frame[f"cfg:{key}"].to_list()), key=level_key) if frame.height else []
        vals = _values(frame, f.metric, f.scope, key, lv) if lv else []
        test, p = stats.rank_test(vals) if len(vals) >= 2 else ("none", None)
        groups.append((vals, lv.index(f.level) if f.level in lv else None))
        rows.append({"figure": f.figure, "claim": f.claim, "slice": _slice(f), "metric": f.metric,
                     "kind": f.kind, "levels": " / ".join(lv),
                     "medians": " / ".join(f"{np.median(x):.3g}" if len(x) else "-" for x in vals),
                     "runs": int(sum(len(x) for x in vals)), "test": test, "p_value": p,
                     "bound": f.bound, "level": f.level})
    for r, (vals, at), ph in zip(rows, groups, stats.holm([r["p_value"] for r in rows]), strict=True):
        r["p_holm"] = ph
        missing = not vals or (r["kind"] in ("above", "below") and at is None)
        r.update({"outcome": "not reproduced", "shift": np.nan} if missing
                 else outcome(r["kind"], vals, ph, at, r["bound"]))
    rows.append(best_setting(m, runs))
    return pl.DataFrame(rows, infer_schema_length=None)


def _slice(f: Finding) -> str:
    held = ", ".join(f"{k}={v}" for k, v in f.held.items())
    return f"{f.varied} varies; {held}" if f.varied else held


def best_setting(m: Measured, runs: pl.DataFrame) -> dict:
    """Thesis 4.3.4: the best setting (table 4.18) by its criteria (equal distances, less idle
    and recharge time, more deposition by relayers, fewer recharges): its rank among the grid's
    settings by the mean of its ranks on the four (medians over runs; settings that tie share
    a rank); reproduced at rank 1, partly in the best quarter."""
    keys = [f"cfg:{GRID_PARAMS[k]}" for k in "ETNS"]
    if not all(k in runs.columns for k in keys):
        return _unranked("all settings", "no grid")
    rec = m.robots.group_by("path").agg(pl.col("recharges").mean().alias("recharges_mean"))
    per = (runs.join(rec, on="path", how="left").group_by(keys)
           .agg(pl.col("distance_iqr").median(), pl.col("idle_recharge").median(),
                pl.col("relayer_share").median(), pl.col("recharges_mean").median()))
    score = (per["distance_iqr"].rank() + per["idle_recharge"].rank()
             + (-per["relayer_share"]).rank() + per["recharges_mean"].rank()) / 4
    # ties share a rank (1 + the settings that score strictly better), and the best among ties
    # is the first in level order: nothing depends on the order polars groups in. A setting
    # whose runs leave a criterion undefined (no median: an incomplete run alone, say) has no
    # score and ranks after every scored one.
    scored = sorted(((sc, setting) for sc, setting in
                     zip(score.to_list(), per.select(keys).iter_rows(), strict=True)
                     if sc is not None), key=lambda r: (r[0], [level_key(str(v)) for v in r[1]]))
    if not scored:
        return _unranked(f"all {per.height} settings", "no setting has all four criteria")
    target = tuple(BEST[k] for k in "ETNS")
    mine = [sc for sc, setting in scored if setting == target]
    at = 1 + sum(sc < mine[0] for sc, _ in scored) if mine else per.height + 1
    best = dict(zip("ETNS", scored[0][1], strict=True))
    outcome = "reproduced" if at == 1 else ("partly" if at <= max(1, per.height // 4) else "not reproduced")
    return {"figure": "4.3.4", "claim": BEST_CLAIM,
            "slice": f"all {per.height} settings", "metric": "mean rank of 4 criteria",
            "kind": "best", "levels": "", "medians": (
                f"its rank {at} of {per.height}" if mine else "not among these settings' scores")
            + "; best here: " + ", ".join(f"{k}={v}" for k, v in best.items()), "runs": runs.height,
            "outcome": outcome}


def _unranked(slice_: str, why: str) -> dict:
    """The best-setting row when no setting can be ranked."""
    return {"figure": "4.3.4", "claim": BEST_CLAIM, "slice": slice_, "outcome": "not reproduced",
            "medians": why}


def counts(table: pl.DataFrame) -> dict[str, int]:
    return {o: int((table["outcome"] == o).sum()) for o in OUTCOMES}
