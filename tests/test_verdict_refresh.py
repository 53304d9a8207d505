"""comparisons/verdict_refresh.py: a written report's verdict block replaced by a new tangling
result's gives the lines the report builder writes with that result (the block is
mesh_reference.verdict_lines, placed verbatim), and the rest of the report is untouched."""
import pytest

from comparisons.markdown import table_safe
from comparisons.mesh_reference import verdict_lines
from comparisons.verdict_refresh import refresh, refreshed


def _result(word, families):
    return {"verdict": word, "interval": [0.0, 0.02], "power": 0.06, "reasons": [f"because {word}"],
            "families": {n: {"members": 10, "rate": r, "ci": 0.0, "u": 0.02, "disorder": 0.0}
                         for n, r in families.items()}}


BEFORE = ["# report", "", "| method | level |", "|---|---|", "| SPH | res 1 |", ""]
AFTER = ["### Particle 8", "", "| a | b |", "|---|---|", "| 1 | 2 |", "", "## Figures", ""]


@pytest.mark.parametrize("old, new", [
    (None, _result("undecided", {"rz_default_res8": 0.0})),
    (_result("undecided", {"rz_default_res8": 0.0}), _result("ordered", {"rz_default_res8": 0.0, "rz_x_res4": 0.0})),
    (_result("ordered", {"a_res1": 0.0, "b_res1": 0.0, "c_res1": 0.1}), None),
])
def test_a_refreshed_report_is_the_report_written_with_the_new_result(old, new):
    lines = BEFORE + table_safe(verdict_lines(old)) + AFTER
    assert refreshed(lines, new) == BEFORE + table_safe(verdict_lines(new)) + AFTER


def test_a_report_without_exactly_one_verdict_block_is_refused_and_left_as_it_was(tmp_path):
    block = table_safe(verdict_lines(_result("undecided", {"rz_default_res8": 0.0})))
    with pytest.raises(ValueError, match="0 verdict blocks"):
        refreshed(BEFORE + AFTER, None)
    with pytest.raises(ValueError, match="2 verdict blocks"):
        refreshed(BEFORE + block + block + AFTER, None)
    # On disk: the new verdict in both report.md and index.html; the same verdict writes nothing.
    (tmp_path / "report.md").write_text("\n".join(BEFORE + block + AFTER))
    (tmp_path / "index.html").write_text("<html><head><title>paper: SPH against FEM</title></head></html>")
    assert refresh(tmp_path, _result("ordered", {"rz_default_res8": 0.0}))
    assert "**Verdict (the tangling study, `reports/tangling/`): ordered**" in (tmp_path / "report.md").read_text()
    page = (tmp_path / "index.html").read_text()
    assert "<title>paper: SPH against FEM</title>" in page and "ordered" in page and "undecided" not in page
    assert not refresh(tmp_path, _result("ordered", {"rz_default_res8": 0.0}))
    assert not list(tmp_path.glob("*.part"))
