"""The late flow over windows (comparisons/analyses/late_flow.py, design §6 "The late flow"):
synthetic level sets whose window values and convergence are known, so each verdict and each
reason the ALE stops being a reference is the rule's, not the code's own output."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from comparisons.analyses.late_flow import (NOT_A_REFERENCE, RATE, RATIO_TO_START, LateQuantity, declarations,
                                            horizon_of, judge, window_value)
from comparisons.vv.checks import load_tolerances
from comparisons.vv.runs import Run
from comparisons.vv.validation import FAIL, PASS

T = np.linspace(0.0, 90.0, 901)
ORDERS = {"sph": 1.0, "fem": 1.0}
WINDOW = ("30-50", 30.0, 50.0, "test")
R_F = LateQuantity("shape.front_radius", "mean", "test")


def _run(method, spacing, front, detached=0.0, t=T):
    """A record whose front radius is `front(t)` (cm) and detached mass `detached` throughout."""
    history = pd.DataFrame({"t": t, "shape.front_radius": front(t), "shape.detached_mass": np.full(t.size, detached),
                            "energy.kinetic": 2.0 - t / 90.0, "outer.mass_2R": 0.01 * t})
    summary = {"method": method, "spacing": spacing} if method == "sph" else {"method": method,
                                                                               "element_size": [spacing, spacing]}
    return Run(f"{method} {spacing}", method, Path("."), summary, history, None)


def _levels(method, spacings, value, c, detached=0.0):
    """First-order levels f(Δ) = value·(1 + c·Δ), constant in time (f ≠ 0)."""
    return [_run(method, d, lambda t, d=d: np.full(t.size, value * (1 + c * d)), detached) for d in spacings]


def test_window_values_are_the_mean_the_rate_and_the_ratio():
    """Over 30–50 µs: the mean of a constant; the rate of 0.01·t is 0.01 g/µs; KE/KE0 of 2 − t/90
    is the mean of (2 − t/90)/2 = 1 − 40/180 (linear: the trapezoid is exact)."""
    run = _run("sph", 0.01, lambda t: np.full(t.size, 1.5))
    assert window_value(run.history, R_F, 30.0, 50.0) == pytest.approx(1.5, rel=1e-14)
    assert window_value(run.history, LateQuantity("outer.mass_2R", RATE, ""), 30.0, 50.0) == pytest.approx(0.01)
    ke = window_value(run.history, LateQuantity("energy.kinetic", RATIO_TO_START, ""), 30.0, 50.0)
    assert ke == pytest.approx(1 - 40.0 / 180.0, rel=1e-12)
    with pytest.raises(ValueError, match="ends at"):
        window_value(_run("sph", 0.01, lambda t: t, t=T[T <= 40.0]).history, R_F, 30.0, 50.0)


def test_agreeing_converged_methods_pass_and_a_ten_percent_offset_fails():
    """SPH and ALE levels converging (first order, Δ halved: a monotone class with observed order
    1) to the same value: E ± U_val inside 5 % is a PASS; the ALE 10 % above (the negative control,
    twice U_max) fails. The ensemble spread here is 0.5 % of the value."""
    sph = _levels("sph", [0.04, 0.02, 0.01], 1.0, 0.2)
    ale = _levels("fem", [0.04, 0.02, 0.01], 1.0, 0.2)
    members = [r.history for r in _levels("fem", [0.01] * 3, 1.0, 0.2)]
    for k, h in enumerate(members):
        h["shape.front_radius"] *= 1.0 + 0.0025 * (k - 1)
    row = judge(sph, ale, [(0.01, members)], R_F, WINDOW, 0.05, ORDERS)
    assert row["verdict"] == PASS, row["detail"]
    assert row["U_ens"] == pytest.approx(0.005 * 1.002, rel=1e-6)         # the range of three members
    assert row["U_D"] == pytest.approx(np.hypot(row["U_num"], row["U_ens"]))
    offset = _levels("fem", [0.04, 0.02, 0.01], 1.1, 0.2)
    members_offset = [r.history for r in _levels("fem", [0.01] * 2, 1.1, 0.2)]
    assert judge(sph, offset, [(0.01, members_offset)], R_F, WINDOW, 0.05, ORDERS)["verdict"] == FAIL


def test_the_ale_stops_being_a_reference_for_each_named_reason():
    """U_D beyond U_max·|D| (an ensemble spread of 20 %), a detached mass beyond U_max, no
    ensemble: each gives the SPH's self-convergence alone, with its reason, never a PASS."""
    sph = _levels("sph", [0.04, 0.02, 0.01], 1.0, 0.2)
    ale = _levels("fem", [0.04, 0.02, 0.01], 1.0, 0.2)
    wide = [r.history for r in _levels("fem", [0.01] * 2, 1.0, 0.2)]
    wide[1]["shape.front_radius"] *= 1.2
    row = judge(sph, ale, [(0.01, wide)], R_F, WINDOW, 0.05, ORDERS)
    assert row["verdict"] == NOT_A_REFERENCE and "U_D" in row["detail"]
    eroded = _levels("fem", [0.04, 0.02, 0.01], 1.0, 0.2, detached=0.2)
    members = [r.history for r in _levels("fem", [0.01] * 2, 1.0, 0.2)]
    row = judge(sph, eroded, [(0.01, members)], R_F, WINDOW, 0.05, ORDERS)
    assert row["verdict"] == NOT_A_REFERENCE and "detached mass" in row["detail"]
    row = judge(sph, ale, [], R_F, WINDOW, 0.05, ORDERS)
    assert row["verdict"] == NOT_A_REFERENCE and "ensemble" in row["detail"]


def test_each_window_takes_the_finest_ensemble_that_reaches_its_end():
    """design §6 "The late flow": U_ens of a window comes from the finest mesh whose members reach
    the window's end. A finer ensemble stopping at 40 µs (spread 20 %, which would stop the ALE
    being a reference) does not speak for 30–50 µs: the coarser one reaching 90 µs (spread 0.5 %)
    does. Before 40 µs the finer one is taken, and its 20 % is beyond U_max."""
    sph = _levels("sph", [0.04, 0.02, 0.01], 1.0, 0.2)
    ale = _levels("fem", [0.04, 0.02, 0.01], 1.0, 0.2)
    coarse = [r.history for r in _levels("fem", [0.01] * 2, 1.0, 0.2)]
    coarse[1]["shape.front_radius"] *= 1.005
    fine = [_run("fem", 0.005, lambda t: np.full(t.size, 1.0 + 0.2 * k), t=T[T <= 40.0]).history for k in range(2)]
    meshes = [(0.01, coarse), (0.005, fine)]
    row = judge(sph, ale, meshes, R_F, WINDOW, 0.05, ORDERS)
    assert row["U_ens"] == pytest.approx(0.005 * 1.002, rel=1e-6) and row["verdict"] == PASS
    early = judge(sph, ale, meshes, R_F, ("20-30", 20.0, 30.0, "test"), 0.05, ORDERS)
    assert early["U_ens"] == pytest.approx(0.2, rel=1e-12) and early["verdict"] == NOT_A_REFERENCE


def test_the_horizon_is_the_first_window_without_a_reference():
    rows = [{"quantity": "a", "start": 20.0, "verdict": PASS, "ale_fine": 1.0},
            {"quantity": "a", "start": 30.0, "verdict": NOT_A_REFERENCE},
            {"quantity": "a", "start": 50.0, "verdict": PASS, "ale_fine": 1.0},
            {"quantity": "b", "start": 20.0, "verdict": PASS, "ale_fine": 1.0}]
    assert horizon_of(rows) == {"a": 30.0, "b": None}


def test_the_declared_windows_and_quantities_are_the_issues():
    """tolerances.toml [late_flow]: the windows 20–30, 30–50, 50–75, 75–90 µs and every late column
    both solvers record (impact/integrals.py), each a declared history column."""
    from impact.contract import HISTORY_COLUMNS

    windows, quantities, u_max = declarations(load_tolerances())
    assert [(w[1], w[2]) for w in windows] == [(20.0, 30.0), (30.0, 50.0), (50.0, 75.0), (75.0, 90.0)]
    assert {q.column for q in quantities} <= set(HISTORY_COLUMNS)
    assert 0 < u_max < 1


def test_the_report_section_says_not_run_below_two_levels_and_otherwise_gives_every_row():
    """comparisons/analyses/late_flow.py: section, the report's part: one SPH level to 90 µs cannot
    make a table ("Not run", naming what it needs); three give one row per quantity and window."""
    from comparisons.analyses.late_flow import section

    tol = load_tolerances()
    windows, quantities, _ = declarations(tol)
    one = section(_levels("sph", [0.01], 1.0, 0.2), [], None, tol)
    assert any(line.startswith("Not run") and "--late-flow" in line for line in one)
    columns = {"mass.r_mean": 1.0, "mass.z_cm": 0.1, "energy.kinetic": 2.0, "outer.mass_1R": 0.1,
               "outer.mass_2R": 0.1, "outer.mass_3R": 0.1, "sheet.thickness_2R": 0.05, "sheet.thickness_3R": 0.03,
               "sheet.thickness_4R": 0.02, "sheet.speed_2R": 0.01}
    levels = _levels("sph", [0.04, 0.02, 0.01], 1.0, 0.2)
    for run in levels:
        for column, value in columns.items():
            run.history[column] = value * (1.0 + 0.001 * run.history["t"])
    lines = section(levels, [], None, tol)
    rows = [line for line in lines if line.startswith("| ") and "---" not in line][1:]    # past the header
    assert len(rows) == len(windows) * len(quantities)
    assert all("SPH ONLY" in row for row in rows)         # no ALE given: never a verdict against it
