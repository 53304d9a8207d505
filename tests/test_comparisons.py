"""The comparison layer: metrics, phases, and the CI gates through the `check` command."""
import numpy as np
import pytest

from comparisons.__main__ import main as comparisons_main
from comparisons.metrics import line_crossings, sprague_geers
from comparisons.phases import find_phases

from .conftest import PAPER


def test_sprague_geers_of_known_signals():
    t = np.linspace(0, 10, 2001)
    m = np.sin(t)
    assert sprague_geers(t, m, m) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    # Scaled by 1.2: magnitude error exactly 0.2, no phase error.
    M, P, C = sprague_geers(t, m, 1.2 * m)
    assert M == pytest.approx(0.2, rel=1e-12) and P == pytest.approx(0.0, abs=1e-7)
    # A quarter-period shift over whole periods is orthogonal: P = 1/2.
    t2 = np.linspace(0, 2 * np.pi * 5, 20001)
    M, P, C = sprague_geers(t2, np.sin(t2), np.cos(t2))
    assert P == pytest.approx(0.5, abs=1e-6) and abs(M) < 1e-6


def test_line_crossings_are_found_where_lines_cross():
    t = np.linspace(0, 4, 401)
    a, b = np.sin(np.pi * t), np.zeros_like(t)   # crosses zero at t = 1, 2, 3
    assert line_crossings(t, [a, b]) == pytest.approx([1.0, 2.0, 3.0], abs=1e-9)


def test_phases_of_synthetic_lines():
    import pandas as pd

    t = np.arange(0, 80, 0.01)
    ramp = np.minimum(t / 0.7, 1.0)        # steady from 0.7 µs
    cols = {"t": t}
    for k, p in enumerate(("p1", "p2", "p8", "p21", "p39", "p63")):
        base = 0.001 * k * ramp
        wobble = np.where((t > 12) & (t < 58), 0.004 * np.sin(3 * t + k), 0.0)
        cols[f"{p}.vr"] = base + (wobble if k else 0.0)
    (end, start, steady), _, _ = find_phases(pd.DataFrame(cols))
    # The lines are within 20 % of their 2-µs mean from about the end of the ramp; they
    # tangle (cross) between 12 and 58 µs, counted in 2-µs bins.
    assert 0.5 < end < 0.8
    assert 10 <= start <= 14 and 56 <= steady <= 60


def test_gates_pass_on_the_ci_runs(paper_run_res1, paper_run_res2, fem_paper_run, capsys):
    """The CI form of `make check`: the declared gates on SPH resolutions 1 and 2 and the FEM
    paper mesh to 10.95 µs, through the same command a user runs."""
    code = comparisons_main(["check", "--case", str(PAPER), "--sph", str(paper_run_res1[1]),
                             "--sph", str(paper_run_res2[1]), "--fem", str(fem_paper_run[1])])
    out = capsys.readouterr()
    assert code == 0, out.out + out.err
    assert "NOT EVALUATED" not in "".join(l for l in out.out.splitlines() if "| gate |" in l)


def test_a_two_resolution_gate_is_not_silently_passed(paper_run_res1, fem_paper_run, capsys):
    code = comparisons_main(["check", "--case", str(PAPER), "--sph", str(paper_run_res1[1]),
                             "--fem", str(fem_paper_run[1])])
    out = capsys.readouterr().out
    assert code == 1
    assert "needs SPH runs at two resolutions" in out


def test_foreign_record_is_a_clear_error(tmp_path, capsys):
    code = comparisons_main(["check", "--case", str(PAPER), "--sph", str(tmp_path)])
    assert code == 2
    assert "not a run record" in capsys.readouterr().err
