"""The open question's verdict written again into finished reports from a new tangling result
(`make tangling-study`), without the runs behind the rest of each report.

    python -m comparisons.verdict_refresh --tangling reports/tangling/result.json reports/paper reports/rz

The verdict block of a report (comparisons/mesh_reference.py: verdict_lines) is a function of
the tangling result alone, so replacing it gives what `python -m comparisons report` would
write with the same runs and the new result. Each report.md and its index.html are replaced
whole (written beside, then renamed), or not at all.
"""
from __future__ import annotations

import argparse
import html
import json
import os
import re
import sys
from pathlib import Path

from .markdown import table_safe, to_html
from .mesh_reference import FAMILY_HEAD, NO_VERDICT, VERDICT_HEAD, verdict_lines


def verdict_block(lines: list[str]) -> tuple[int, int]:
    """(first, one past the last) line of the verdict block in a report's lines: its verdict
    line to the blank line after the family table, or the no-verdict line and its blank."""
    starts = [i for i, line in enumerate(lines) if line.startswith((VERDICT_HEAD, NO_VERDICT))]
    if len(starts) != 1:
        raise ValueError(f"the report has {len(starts)} verdict blocks (a line starting "
                         f"{VERDICT_HEAD!r} or {NO_VERDICT!r}), not one")
    first = starts[0]
    if lines[first].startswith(NO_VERDICT):
        return first, first + 2
    table = next((k for k in range(first, len(lines)) if lines[k].startswith(FAMILY_HEAD)), None)
    if table is None:
        raise ValueError(f"the verdict block at line {first + 1} has no family table ({FAMILY_HEAD!r})")
    end = table
    while end < len(lines) and lines[end].startswith("|"):
        end += 1
    return first, min(end + 1, len(lines))


def refreshed(lines: list[str], tangling) -> list[str]:
    """The report's lines with its verdict block replaced by `tangling`'s."""
    first, end = verdict_block(lines)
    return lines[:first] + table_safe(verdict_lines(tangling)) + lines[end:]


def _replace(path: Path, text: str):
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(text)
    os.replace(tmp, path)


def refresh(report_dir: Path, tangling) -> bool:
    """Rewrite report_dir's report.md and index.html with `tangling`'s verdict; False when the
    block was already that verdict (nothing is written)."""
    md = report_dir / "report.md"
    lines = md.read_text().split("\n")
    new = refreshed(lines, tangling)
    if new == lines:
        return False
    page = report_dir / "index.html"
    title = re.search(r"<title>(.*?)</title>", page.read_text()) if page.exists() else None
    if title is None:
        raise ValueError(f"{page}: no index.html with a <title> beside report.md")
    body = new[:-1] if new and new[-1] == "" else new        # report.md ends with one newline
    html_text = to_html(body, report_dir, title=html.unescape(title.group(1)))
    _replace(md, "\n".join(new))
    _replace(page, html_text)
    return True


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m comparisons.verdict_refresh", description=__doc__.splitlines()[0])
    ap.add_argument("--tangling", required=True, help="the tangling study's result.json")
    ap.add_argument("reports", nargs="+", help="a written report's directory (report.md, index.html)")
    args = ap.parse_args(argv)
    try:
        tangling = json.loads(Path(args.tangling).read_text())
        for d in args.reports:
            print(f"{d}: {'verdict rewritten' if refresh(Path(d), tangling) else 'verdict unchanged'}")
    except (OSError, ValueError, KeyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
