"""The report's "The thesis's findings" section: one row per finding of thesis section 4.3
(metrics/findings.py), its outcome by the one rule, the counts; and, when the recordings hold
more than one block of ten seeds (the thesis ran ten), each block's outcomes side by side, so a
finding that turns with the seeds shows. Recordings that vary settings besides the thesis grid's
four (a sensitivity experiment: data/experiments/sensitivity.toml) are never pooled: each
variant is judged alone and the variants' outcomes are shown side by side."""

from __future__ import annotations

import polars as pl

from swarmlog.levels import GRID_PARAMS
from swarmlog.metrics.api import Measured
from swarmlog.metrics.findings import OUTCOME_RULE, OUTCOMES, counts, evaluate
from swarmlog.metrics.report_doc import Block

SEED_BLOCK = 10  # the thesis's ten seeds per setting
INTRO = ("Every verdict and direction bullet of thesis section 4.3 (figures 4.4-4.19) and its "
         "best-setting conclusion (4.3.4), tested on these recordings. docs/reproduction.md "
         "gives the mechanism behind each that does not come out. ")


GRID = tuple(f"cfg:{k}" for k in GRID_PARAMS.values())
UNSET = "(unset)"  # a key a recording's version did not have


def _by_seed_block(m: Measured) -> list[tuple[str, Measured]]:
    block = m.runs["seed"] // SEED_BLOCK
    names = sorted(set(block.to_list()))
    if len(names) < 2:
        return []
    return [(f"seeds {b * SEED_BLOCK}-{b * SEED_BLOCK + SEED_BLOCK - 1}", m.of_runs(block == b))
            for b in names]


def _variant_keys(m: Measured) -> list[str]:
    """The settings besides the grid's four that differ between the runs (not the seed, not
    the run's own name)."""
    skip = set(GRID) | {"cfg:run.seed", "cfg:seed", "cfg:name"}
    return [k for k in m.runs.columns if k.startswith("cfg:") and k not in skip
            and m.runs[k].fill_null(UNSET).n_unique() > 1]


def _by_variant(m: Measured, keys: list[str]) -> list[tuple[str, Measured]]:
    label = pl.concat_str([pl.lit(k[4:] + "=") + pl.col(k).cast(pl.String).fill_null(UNSET)
                           for k in keys], separator=", ")
    names = m.runs.select(label.alias("v"))["v"]
    return [(v, m.of_runs(names == v)) for v in sorted(set(names.to_list()))]


def _side_by_side(table: pl.DataFrame, parts: list[tuple[str, Measured]], first: str | None):
    """Each part's outcomes in a column (and the pooled ones first, if any); the count lines;
    how many findings differ between the parts."""
    side = pl.DataFrame({"figure": table["figure"], "claim": table["claim"]})
    if first:
        side = side.with_columns(pl.Series(first, table["outcome"].to_list()))
    lines = []
    for label, sub in parts:
        t = evaluate(sub)
        side = side.with_columns(pl.Series(label, t["outcome"].to_list()))
        lines.append(f"{label} ({sub.runs.height} runs): {_count_line(counts(t))}")
    turned = side.filter(pl.concat_list([pl.col(b[0]) for b in parts]).list.n_unique() > 1)
    return side, lines, turned.height


def _shown(t: pl.DataFrame) -> pl.DataFrame:
    def shift(r: dict) -> str:
        if r.get("kind") == "best":
            return "-"
        if r.get("kind") in ("above", "below"):
            return f"median {r['level_median']:.3g} vs {r['bound']:.2g} (p {r['level_p']:.2g})" \
                if r.get("level_median") == r.get("level_median") and r.get("level_median") is not None \
                else "-"
        s, lo, hi = r.get("shift"), r.get("ci_low"), r.get("ci_high")
        if s is None or s != s:
            return "-"
        return f"{s:+.3g} [{lo:+.3g}, {hi:+.3g}]" if lo == lo and lo is not None else f"{s:+.3g}"
    rows = []
    for r in t.iter_rows(named=True):
        p = r.get("p_holm")
        rows.append({"figure": r["figure"], "claim": r["claim"], "slice": r["slice"],
                     "levels": r.get("levels") or "", "medians over runs": r.get("medians") or "",
                     "runs": r.get("runs"), "test": r.get("test") or "-",
                     "p (Holm)": "-" if p is None or p != p else f"{p:.2g}",
                     "shift / level [95%]": shift(r), "outcome": r["outcome"]})
    return pl.DataFrame(rows)


def _count_line(c: dict[str, int]) -> str:
    return ", ".join(f"{c[o]} {o}" for o in OUTCOMES)


def findings_sections(m: Measured) -> list[Block]:
    """Empty unless the recordings hold the thesis grid's settings (the energy, timeout, robots
    and strategy levels the findings' slices name)."""
    if not all(k in m.runs.columns and m.runs[k].n_unique() > 1 for k in GRID):
        return []
    head = [Block("h2", "The thesis's findings"), Block("p", INTRO + OUTCOME_RULE)]
    varied = _variant_keys(m)
    if varied:  # never pool runs of different settings: each variant alone
        parts = _by_variant(m, varied)
        side, lines, turned = _side_by_side(evaluate(parts[0][1]), parts, None)
        return head + [
            Block("p", f"These runs vary {', '.join(k[4:] for k in varied)} besides the thesis "
                       f"grid: each variant is judged on its own runs. {turned} of {side.height} "
                       "findings change outcome between the variants."),
            Block("list", items=lines), Block("table", df=side)]
    table = evaluate(m)
    doc = head + [Block("p", f"All {m.runs.height} runs: {_count_line(counts(table))} "
                             f"(of {table.height})."),
                  Block("table", df=_shown(table))]
    blocks = _by_seed_block(m)
    if blocks:
        side, lines, turned = _side_by_side(table, blocks, "all seeds")
        doc += [Block("h2", "The thesis's findings, seed block by seed block"),
                Block("p", "The same rule on each block of ten seeds alone (the thesis ran ten "
                           f"per setting). {turned} of {side.height} findings change "
                           "outcome between the blocks."),
                Block("list", items=lines), Block("table", df=side)]
    return doc
