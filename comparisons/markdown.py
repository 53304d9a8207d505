"""The report's Markdown: tables made safe for any GFM reader, and the self-contained HTML page.

The report's tables are written as lines `| a | b |`, whose cells may hold formulas with bars
(`|E| ≤ U_val`, `|τ|`). In GitHub-flavoured Markdown a bare `|` splits a cell, so
`table_safe` escapes every bar that is not a separator. A separator is a bar at the start or
the end of a row, or one with a space on each side; a bar inside a formula touches a symbol on
one side. It also puts blank lines around each table, without which a table after a list item
or a paragraph is read as their continuation. `to_html` renders with markdown-it-py (CommonMark
and GFM tables) and inlines the figures as data URIs, so index.html has no external reference.
"""
from __future__ import annotations

import base64
import html
import re
from pathlib import Path

# A bar that is a separator: the row's first or last character, or " | ".
_CONTENT_BAR = re.compile(r"(?<=\S)\|(?=\S)|(?<=\S)\|(?= )|(?<= )\|(?=\S)")


def cell(text) -> str:
    """Free text (a run's message) as one table cell: every bar escaped."""
    return str(text).replace("|", "\\|")


def _is_table_line(line: str) -> bool:
    return line.startswith("|")


def _escape_row(line: str) -> str:
    inner = line.rstrip()
    if not (inner.startswith("|") and inner.endswith("|")) or len(inner) < 2:
        return line
    body = inner[1:-1]
    if set(body.replace("|", "").strip()) <= set("-: "):    # the |---|---| line
        return line
    # Bars already escaped stay as they are.
    body = _CONTENT_BAR.sub(lambda m: "\\|" if body[m.start() - 1:m.start()] != "\\" else "|", body)
    return "|" + body + "|"


def table_safe(lines: list[str]) -> list[str]:
    """The report's lines with content bars in table rows escaped and a blank line before and
    after every table."""
    out: list[str] = []
    for line in "\n".join(lines).split("\n"):     # an element may hold several lines (a whole table)
        table = _is_table_line(line)
        if table and out and out[-1].strip() and not _is_table_line(out[-1]):
            out.append("")
        if not table and out and _is_table_line(out[-1]) and line.strip():
            out.append("")
        out.append(_escape_row(line) if table else line)
    return out


def table_shapes(lines: list[str]) -> list[tuple[int, int]]:
    """(rows, columns) of each GFM table in `lines` as a GFM reader splits it (the header and
    the body rows; the delimiter row left out); a table whose rows differ in width has its
    widest row's width. What the browser test compares the page's tables with."""
    shapes, rows = [], []

    def cells(row):
        return len(re.split(r"(?<!\\)\|", row.strip()[1:-1]))

    for line in "\n".join(lines).split("\n") + [""]:
        if _is_table_line(line):
            rows.append(line)
            continue
        if rows:
            body = [r for r in rows if not set(r.replace("|", "").strip()) <= set("-: ")]
            shapes.append((len(body), max(cells(r) for r in body)))
            rows = []
    return shapes


def to_html(lines: list[str], out: Path, title: str = "jetbench report") -> str:
    """index.html of the report: markdown-it-py's rendering of `table_safe(lines)`, with each
    image read from `out` and inlined as a data URI."""
    from markdown_it import MarkdownIt

    md = MarkdownIt("commonmark", {"html": False}).enable("table")
    tokens = md.parse("\n".join(table_safe(lines)) + "\n")
    for token in tokens:
        for child in token.children or ():
            if child.type == "image":
                src = child.attrGet("src")
                data = base64.b64encode((Path(out) / src).read_bytes()).decode()
                child.attrSet("src", f"data:image/png;base64,{data}")
    body = md.renderer.render(tokens, md.options, {})
    style = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}"
             "table{border-collapse:collapse;font-size:12px;margin:1em 0}"
             "td,th{border:1px solid #ccc;padding:3px 5px;vertical-align:top}"
             "img{max-width:100%}code{background:#f3f3f3}")
    return (f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            f"<style>{style}</style></head><body>\n{body}</body></html>\n")
