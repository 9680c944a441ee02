"""The report as a list of blocks, rendered twice: report.md (figures as PNG links) and
report.html (one self-contained page: figures embedded as SVG, no server, no network)."""

from __future__ import annotations

import html
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import polars as pl


@dataclass
class Block:
    kind: str  # h1, h2, p, fig, table, list
    text: str = ""
    files: list[Path] = field(default_factory=list)  # fig: its SVG and PNG
    df: pl.DataFrame | None = None
    items: list[str] = field(default_factory=list)


def _cell(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}" if math.isfinite(v) else "-"
    return "-" if v is None else str(v)


def md_table(df: pl.DataFrame) -> str:
    cols = df.columns
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in df.iter_rows():
        lines.append("| " + " | ".join(_cell(v) for v in row) + " |")
    return "\n".join(lines)


def render_md(blocks: list[Block], out: Path) -> str:
    md: list[str] = []
    for b in blocks:
        if b.kind == "h1":
            md += [f"# {b.text}", ""]
        elif b.kind == "h2":
            md += [f"## {b.text}", ""]
        elif b.kind == "p":
            md += [b.text, ""]
        elif b.kind == "fig":
            png = next(f for f in b.files if f.suffix == ".png")
            md += [f"![{png.stem}]({png.relative_to(out)})", "", f"*{b.text}*", ""]
        elif b.kind == "table":
            md += [md_table(b.df), ""]
        elif b.kind == "list":
            md += [f"- {it}" for it in b.items] + [""]
    return "\n".join(md)


_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; color: #222;
       line-height: 1.45; padding: 0 1em; }
h1 { border-bottom: 2px solid #2e86de; padding-bottom: .2em; }
h2 { margin-top: 2em; border-bottom: 1px solid #ddd; }
table { border-collapse: collapse; font-size: 0.85em; margin: .5em 0 1em; }
th, td { border: 1px solid #ccc; padding: 2px 6px; text-align: right; }
th { background: #f3f5f8; } td:first-child, th:first-child { text-align: left; }
figure { margin: 1em 0; } figure svg { max-width: 100%; height: auto; }
figcaption { font-size: 0.85em; color: #555; }
"""


def _svg(path: Path) -> str:
    text = path.read_text(encoding="utf-8")
    text = re.sub(r"<\?xml[^>]*\?>\s*", "", text)
    return re.sub(r"<!DOCTYPE[^>]*>\s*", "", text)


def _html_table(df: pl.DataFrame) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in df.columns)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(_cell(v))}</td>" for v in row) + "</tr>"
                   for row in df.iter_rows())
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def render_html(blocks: list[Block], title: str) -> str:
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>{html.escape(title)}"
             f"</title><style>{_STYLE}</style></head><body>"]
    for b in blocks:
        if b.kind in ("h1", "h2"):
            parts.append(f"<{b.kind}>{html.escape(b.text)}</{b.kind}>")
        elif b.kind == "p":
            parts.append(f"<p>{html.escape(b.text)}</p>")
        elif b.kind == "fig":
            svg = next(f for f in b.files if f.suffix == ".svg")
            parts.append(f"<figure>{_svg(svg)}<figcaption>{html.escape(b.text)}</figcaption></figure>")
        elif b.kind == "table":
            parts.append(_html_table(b.df))
        elif b.kind == "list":
            parts.append("<ul>" + "".join(f"<li>{html.escape(i)}</li>" for i in b.items) + "</ul>")
    parts.append("</body></html>")
    return "\n".join(parts)
