"""The report page in a real browser: a freshly built index.html rendered by headless
Chromium (Debian's package, installed by `make venv` and `.ci/run`).

A probe script, put at the top of a copy of the page, records every error the page raises
(scripts, console.error, resources that fail to load) and, once the page has loaded, what
a reader sees: each figure's decoded width, each table's rows and columns, the headings, and
any line of text still starting with Markdown's `#`. Chromium's --dump-dom hands it back.
"""
from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from comparisons.__main__ import main as comparisons_main
from comparisons.report.markdown import table_shapes
from .conftest import PAPER, ROOT

# Whole runs, clusters or a browser: `make test`, not `make test-fast`.
pytestmark = pytest.mark.integration


PROBE = """<script>
(function () {
  var errors = [];
  window.addEventListener('error', function (e) {
    var t = e.target || {};
    errors.push(t.tagName ? 'failed to load ' + t.tagName + ' ' + String(t.src || t.href).slice(0, 80)
                          : 'error: ' + e.message);
  }, true);
  var consoleError = console.error;
  console.error = function () { errors.push('console.error: ' + Array.from(arguments).join(' ')); consoleError.apply(console, arguments); };
  window.addEventListener('load', function () {
    // The first screen, before anything is opened: where the findings box lies.
    var box = document.querySelector('#findings + blockquote');
    var findings = box ? [box.getBoundingClientRect().top, window.innerWidth, window.innerHeight] : null;
    Array.from(document.querySelectorAll('details')).forEach(function (d) { d.open = true; });
    var folded = document.querySelectorAll('details').length;
    var tables = Array.from(document.querySelectorAll('table')).map(function (t) {
      var rows = Array.from(t.querySelectorAll('tr'));
      return [rows.length, Math.max.apply(null, rows.map(function (r) { return r.children.length; }))];
    });
    var images = Array.from(document.images).map(function (i) { return i.complete ? i.naturalWidth : 0; });
    var marks = document.body.innerText.split('\\n').filter(function (l) { return /^#{1,6}\\s/.test(l.trim()); });
    var headings = Array.from(document.querySelectorAll('h1,h2,h3,h4')).map(function (h) { return h.tagName + ' ' + h.textContent; });
    var out = document.createElement('pre');
    out.id = 'jetbench-probe';
    var ids = Array.from(document.querySelectorAll('h2')).map(function (h) { return h.id; });
    var links = Array.from(document.querySelectorAll('a[href^="#"]')).map(function (a) { return a.getAttribute('href').slice(1); });
    out.textContent = JSON.stringify({errors: errors, tables: tables, images: images, marks: marks, headings: headings,
                                      text: document.body.innerText, findings: findings, folded: folded,
                                      ids: ids, links: links});
    document.body.appendChild(out);
  });
})();
</script>"""


# The first screen a reader meets (issue 41: the findings must be on it): 1400 × 1000 px.
FIRST_SCREEN = (1400, 1000)


def _chromium() -> str:
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    # Not a skip: the page is the report's main output, and `make venv` installs Chromium.
    assert path, "Debian's chromium is not installed (make venv installs it as root: apt-get install chromium)"
    return path


def _flags(chromium):
    return [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--allow-file-access-from-files"]


def probe_page(index: Path) -> dict:
    """What the probe records of `index` (a copy with the probe is rendered; the page is untouched)."""
    page = index.read_text()
    assert page.count("<head>") == 1
    probed = index.with_name(".probe-" + index.name)
    probed.write_text(page.replace("<head>", "<head>" + PROBE, 1))
    try:
        res = subprocess.run(_flags(_chromium()) + [f"--window-size={FIRST_SCREEN[0]},{FIRST_SCREEN[1]}",
                                                    "--virtual-time-budget=10000", "--dump-dom", probed.as_uri()],
                             capture_output=True, text=True, timeout=120)
    finally:
        probed.unlink()
    m = re.search(r'<pre id="jetbench-probe">(.*?)</pre>', res.stdout, re.S)
    assert m, f"the probe did not report (exit {res.returncode}): {res.stderr[-2000:]}"
    import html
    return json.loads(html.unescape(m.group(1)))


def screenshot(index: Path, png: Path):
    res = subprocess.run(_flags(_chromium()) + ["--window-size=1280,2400", f"--screenshot={png}", index.as_uri()],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and png.stat().st_size > 0, res.stderr[-2000:]


def assert_page_shows_the_report(report_dir: Path):
    md_lines = (report_dir / "report.md").read_text().split("\n")
    seen = probe_page(report_dir / "index.html")
    assert seen["errors"] == []
    # Every figure of report.md is an image that decodes (inlined as a data URI).
    n_figures = sum(1 for line in md_lines if line.startswith("!["))
    assert len(seen["images"]) == n_figures > 0 and min(seen["images"]) > 0, seen["images"]
    # Every Markdown table is one HTML table with the same rows and columns (header + body).
    shapes = table_shapes(md_lines)
    assert [tuple(t) for t in seen["tables"]] == [(rows, cols) for rows, cols in shapes]
    assert seen["marks"] == []                      # no literal "## ..." left as text
    heads = [h for line in md_lines if (h := re.match(r"(#{1,4}) (.*)", line))]
    assert [h.split(" ", 1)[0] for h in seen["headings"]] == [f"H{len(m.group(1))}" for m in heads]
    # The verdicts: the checks table's header and the V&V 20 sentence are in the page.
    # (the value and limit columns may name what they hold for validations: |E| and U_max)
    assert re.search(r"check\tkind\trun\tvalue[^\t\n]*\tlimit[^\t\n]*\tresult", seen["text"])
    return seen


def test_the_report_page_renders_in_chromium(paper_run_res1, fem_paper_run, tmp_path):
    """A report built now from the CI runs: its figures decode, its tables are tables of the
    report.md's shapes, no heading mark is left as text, no error is raised, and the checks
    are in the page. A screenshot is saved beside it."""
    out = tmp_path / "report"
    code = comparisons_main(["report", "--case", str(PAPER), "--sph", str(paper_run_res1[1]),
                             "--fem", str(fem_paper_run[1]), "--out", str(out)])
    assert code == 0
    seen = assert_page_shows_the_report(out)
    assert "What this workbench finds" in seen["text"]
    assert_page_leads_with_its_findings(seen)
    screenshot(out / "index.html", out / "index.png")
    assert (out / "index.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_report_out_is_refused_where_a_report_would_write_over_a_users_files(paper_run_res1, fem_paper_run,
                                                                              tmp_path, capsys):
    """Data loss 2 of issue 40: `report --out R` replaced a user's R/report.md silently, and
    followed a link. A directory no report wrote, a file or a link is exit 2 with one line, and
    every byte is kept; the refusal comes before anything is written."""
    mine = tmp_path / "R"
    mine.mkdir()
    (mine / "report.md").write_text("mine\n")
    afile = tmp_path / "afile"
    afile.write_text("mine\n")
    link = tmp_path / "link"
    link.symlink_to(mine)
    before = {str(p): p.read_bytes() for p in tmp_path.rglob("*") if p.is_file() and not p.is_symlink()}
    for out, words in ((mine, "is a directory that no report wrote (it holds report.md)"),
                       (afile, "is a file, not a report's directory"), (link, "is a symbolic link")):
        code = comparisons_main(["report", "--case", str(PAPER), "--sph", str(paper_run_res1[1]),
                                 "--fem", str(fem_paper_run[1]), "--out", str(out)])
        err = capsys.readouterr().err
        assert code == 2 and words in err and err.count("\n") == 1, err
    after = {str(p): p.read_bytes() for p in tmp_path.rglob("*") if p.is_file() and not p.is_symlink()}
    assert after == before


def test_a_damaged_snapshot_stops_the_report_before_it_writes_anything(paper_run_res1, fem_paper_run, tmp_path,
                                                                        capsys):
    """Issue 40, 9: a truncated VTU gave exit 1 and a partial report. It is exit 2 with one line
    naming the file, and the report's directory holds nothing of the report (it is built beside
    it and moved in only whole)."""
    import shutil

    sph = tmp_path / "sph"
    shutil.copytree(paper_run_res1[1], sph)
    vtu = sorted((sph / "snapshots").glob("*.vtu"))[-1]
    vtu.write_bytes(vtu.read_bytes()[:200])
    out = tmp_path / "report"
    code = comparisons_main(["report", "--case", str(PAPER), "--sph", str(sph), "--fem", str(fem_paper_run[1]),
                             "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and f"{vtu}: damaged snapshot" in err and err.count("\n") == 1, err
    assert [p.name for p in out.iterdir()] == [".jetbench-report"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report", "sph"]      # no stage left beside


def test_the_committed_report_page_renders_in_chromium():
    """The committed reports/paper/index.html (what a reader opens first) passes the same."""
    assert_page_shows_the_report(ROOT / "reports" / "paper")


def assert_page_leads_with_its_findings(seen: dict):
    """Issue 41, 2: the findings box starts on the first screen (1400 × 1000), every section
    has its anchor and the contents link to each one, and the long tables are folded."""
    assert seen["findings"] is not None, "no findings box under a 'Findings' heading"
    top, width, height = seen["findings"]
    # The window is FIRST_SCREEN; the viewport inside it is that less the browser's frame.
    assert width == FIRST_SCREEN[0] and 0.8 * FIRST_SCREEN[1] <= height <= FIRST_SCREEN[1], seen["findings"]
    assert 0 <= top < 0.5 * height, seen["findings"]
    assert all(seen["ids"]) and set(seen["ids"]) <= set(seen["links"]) | {"findings", "contents"}
    assert set(seen["links"]) <= set(seen["ids"])                   # no link into nowhere
    assert seen["folded"] >= 1


def test_a_broken_page_fails_the_probe(tmp_path):
    """Negative control of the probe itself: a page with a missing figure, a heading mark left as
    text and a table split by a bare bar fails it."""
    report = tmp_path / "r"
    report.mkdir()
    lines = ["# t", "", "## Checks", "", "| check | kind | run | value | limit | result |", "|---|---|---|---|---|---|",
             "| a | gate | r | 1 | 2 | PASS |", "", "![missing](nowhere.png)", ""]
    (report / "report.md").write_text("\n".join(lines))
    (report / "index.html").write_text(
        "<!doctype html><html><head><meta charset='utf-8'></head><body><h1>t</h1><p>## Checks</p>"
        "<table><tr><td>check | kind | run | value | limit | result</td></tr></table>"
        "<img src='nowhere.png'></body></html>")
    seen = probe_page(report / "index.html")
    assert seen["images"] == [0] and seen["marks"] == ["## Checks"] and seen["tables"] == [[1, 1]]
    assert any("failed to load IMG" in e for e in seen["errors"])
    with pytest.raises(AssertionError):
        assert_page_shows_the_report(report)
    with pytest.raises(AssertionError):           # no findings box at all
        assert_page_leads_with_its_findings(seen)
    # A findings box below the first screen (after 1500 px of other content) fails it too.
    (report / "index.html").write_text(
        "<!doctype html><html><head><meta charset='utf-8'></head><body><h1>t</h1><div style='height:1500px'></div>"
        "<h2 id='findings'>Findings</h2><blockquote>late</blockquote><details><table></table></details></body></html>")
    late = probe_page(report / "index.html")
    assert late["findings"][0] > FIRST_SCREEN[1]
    with pytest.raises(AssertionError):
        assert_page_leads_with_its_findings(late)
