"""The run-record contract (design §3): atomic directory, summary keys, readable errors."""
import json

import numpy as np
import pytest

from impact.contract import SUMMARY_KEYS, RecordError
from impact.reading import read_history, read_snapshots, read_summary
from impact.records import RunRecordWriter


def test_record_appears_only_when_finished(tmp_path):
    out = tmp_path / "rec"
    w = RunRecordWriter(out, "sph", "demo", "abc")
    w.add_history({"t": 0.0, "x.p": 1.0})
    w.add_snapshot(0.0, np.zeros((2, 3)), {"pressure": np.array([1.0, 2.0])})
    assert not out.exists()  # nothing under the final name while the run is going
    w.finish("complete", "ok", 0.0, 0, 0.1, n_particles=2)
    summary = read_summary(out)
    assert set(SUMMARY_KEYS) <= set(summary) and summary["status"] == "complete"
    assert read_history(out).columns.tolist() == ["t", "x.p"]
    (t, path), = read_snapshots(out)
    assert t == 0.0 and path.is_file()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_damaged_and_foreign_records_give_clear_errors(tmp_path):
    with pytest.raises(RecordError, match="no summary.json"):
        read_summary(tmp_path)
    (tmp_path / "summary.json").write_text("{not json")
    with pytest.raises(RecordError, match="damaged summary"):
        read_summary(tmp_path)
    (tmp_path / "summary.json").write_text(json.dumps({"method": "sph"}))
    with pytest.raises(RecordError, match="missing"):
        read_summary(tmp_path)


def test_the_records_the_solvers_write_keep_the_contract(paper_run_res1, fem_paper_run, tmp_path):
    """Both writers' records hold every key and column impact/contract.py declares for their
    method (what comparisons/ reads); a record without one of them is named as breaking it."""
    import shutil

    from impact.contract import METHOD_FIELDS
    from impact.record_check import check_record

    for out in (paper_run_res1[1], fem_paper_run[1]):
        assert check_record(out) == []
    broken = tmp_path / "broken"
    shutil.copytree(paper_run_res1[1], broken)
    summary = json.loads((broken / "summary.json").read_text())
    for key in ("versions", "h0"):
        summary.pop(key)
    (broken / "summary.json").write_text(json.dumps(summary))
    problems = check_record(broken)
    assert len(problems) == 2 and "'versions'" in problems[0] and "'h0'" in problems[1]
    assert "h0" in METHOD_FIELDS["sph"]
