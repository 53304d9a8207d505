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


def test_a_record_carries_its_units_and_provenance_and_reads_back_with_them(paper_run_res1, fem_paper_run):
    """Issue 41, 4: history.csv headers had no units (p8.vz = -0.01 meant -100 m/s), the
    resolved case was bare numbers, the VTUs had no TIME, and nothing said when, where or how
    a record was made. The record contract (design §3) now has every one of them, for both
    solvers, and `jetbench.read_run` hands the history back with its units."""
    import socket
    from datetime import datetime

    import meshio

    import jetbench
    from impact.contract import COLUMN_UNITS, PROBE_UNITS, SNAPSHOT_UNITS
    from impact.units import registry

    ureg = registry()
    for d in (paper_run_res1[1], fem_paper_run[1]):
        run = jetbench.read_run(d)
        s, units = run.summary, run.history.attrs["units"]
        assert list(units) == list(run.history.columns)                    # every column, no other
        assert units["t"] == "us" and units["p8.vz"] == "cm/us" and units["p8.p"] == "Mbar"
        # Each unit is one pint reads as the dimension its quantity has (a velocity is a length
        # per time): the map cannot be a list of labels.
        assert ureg("cm/us").dimensionality == ureg(PROBE_UNITS["vz"]).dimensionality
        assert ureg(COLUMN_UNITS["outer.momentum_r"]).dimensionality == ureg("g*cm/us").dimensionality
        case_units = s["resolved_case"]["units"]
        assert set(case_units) == set(s["resolved_case"]["values"])
        assert case_units["impact.velocity"] == "cm/us" and case_units["geometry.radius"] == "cm"
        started, ended = (datetime.fromisoformat(s[k]) for k in ("started_at", "ended_at"))
        assert started <= ended and started.utcoffset().total_seconds() == 0
        assert s["host"] == socket.gethostname() and s["threads"] >= 1 and s["compile_s"] >= 0.0
        log = (d / "log.txt").read_text().splitlines()
        assert " start: " in log[0] and log[-1].endswith(f"{s['status']}: {s['message']}")
        for t, vtu in run.snapshots:
            mesh = meshio.read(vtu)
            assert mesh.field_data["TIME"][0] == t                          # the pvd's time, exactly
            named = {k for k in mesh.field_data if k.startswith("unit of ")}
            for field in [*mesh.point_data, *mesh.cell_data]:
                assert f"unit of {field}: {SNAPSHOT_UNITS[field]}" in named, field
