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


def heading_anchors(titles) -> list[str]:
    """The anchors GitHub gives headings of these titles (lower case, punctuation other than
    `-` and `_` dropped, spaces to `-`, a repeated one suffixed -1, -2, …); the page's own
    headings get the same ids (`to_html`), so report.md's contents link on GitHub and in
    index.html alike."""
    seen: dict[str, int] = {}
    out = []
    for title in titles:
        base = re.sub(r"[^\w\- ]", "", title.strip().lower()).replace(" ", "-")
        n = seen.get(base, 0)
        seen[base] = n + 1
        out.append(base if n == 0 else f"{base}-{n}")
    return out


# A table of more rows than this is folded (<details>) on the page, with its size in words.
FOLD_ROWS = 25


def _fold_long_tables(tokens, md):
    """Wrap each table of more than FOLD_ROWS body rows in <details>, its summary saying how
    many rows it has (the page stays readable; report.md keeps every table open)."""
    from markdown_it.token import Token

    out, i = [], 0
    while i < len(tokens):
        token = tokens[i]
        if token.type == "table_open":
            j = next(k for k in range(i, len(tokens)) if tokens[k].type == "table_close")
            rows = sum(1 for t in tokens[i:j] if t.type == "tr_open") - 1
            if rows > FOLD_ROWS:
                opening = Token("html_block", "", 0)
                opening.content = f"<details><summary>a table of {rows} rows (open it)</summary>\n"
                closing = Token("html_block", "", 0)
                closing.content = "</details>\n"
                out += [opening, *tokens[i:j + 1], closing]
                i = j + 1
                continue
        out.append(token)
        i += 1
    return out


def to_html(lines: list[str], out: Path, title: str = "jetbench report") -> str:
    """index.html of the report: markdown-it-py's rendering of `table_safe(lines)`, with each
    image read from `out` and inlined as a data URI, each heading given its anchor
    (`heading_anchors`) and each long table folded. The findings box (the blockquote under
    "## Findings") is styled as a box."""
    from markdown_it import MarkdownIt

    md = MarkdownIt("commonmark", {"html": False}).enable("table")
    tokens = md.parse("\n".join(table_safe(lines)) + "\n")
    headings = [(k, tokens[k + 1].content) for k, t in enumerate(tokens) if t.type == "heading_open"]
    for (k, _), anchor in zip(headings, heading_anchors(text for _, text in headings)):
        tokens[k].attrSet("id", anchor)
    for token in tokens:
        for child in token.children or ():
            if child.type == "image":
                src = child.attrGet("src")
                data = base64.b64encode((Path(out) / src).read_bytes()).decode()
                child.attrSet("src", f"data:image/png;base64,{data}")
    tokens = _fold_long_tables(tokens, md)
    body = md.renderer.render(tokens, md.options, {})
    style = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}"
             "table{border-collapse:collapse;font-size:12px;margin:1em 0}"
             "td,th{border:1px solid #ccc;padding:3px 5px;vertical-align:top}"
             "img{max-width:100%}code{background:#f3f3f3}"
             "blockquote{border:2px solid #345;background:#f3f6fb;margin:1em 0;padding:.4em 1.2em}"
             "details{margin:1em 0}summary{cursor:pointer;color:#345}")
    return (f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            f"<style>{style}</style></head><body>\n{body}</body></html>\n")


def write_page(out: Path, lines: list[str], title: str) -> Path:
    """A study's page beside its tables.md: index.html of `lines` under the heading `title`
    (the tangling, erosion and late-shape studies, which write no report.md)."""
    page = Path(out) / "index.html"
    page.write_text(to_html([f"# {title}", "", *lines], out, title=title))
    return page
