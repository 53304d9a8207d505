"""Curves judged over windows (comparisons/vv/curves.py, design §6 "Curves"): a window's mean, end
value and rate against their definitions on histories whose integrals are known, the scale and
the signal floor, and the verdict of whole synthetic families (levels that converge on the
reference PASS, a family off by 20 % FAILs, too few levels are NOT RUN), on records built here."""
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from comparisons.vv import curves
from comparisons.vv.checks import load_tolerances
from comparisons.vv.runs import Run

T = np.linspace(0.0, 12.0, 1201)


def test_window_statistics_of_a_line_and_a_parabola():
    """y = 2t: the mean over [1, 5] is 6, the end value 10, the rate 2; y = t²: the mean over
    [0, 3] is 3 to the trapezoid's error on a 0.01 µs grid (h²/6·y'' = 3.3e-5)."""
    assert curves.window_statistic(T, 2 * T, (1.0, 5.0), "mean") == pytest.approx(6.0, rel=1e-12)
    assert curves.window_statistic(T, 2 * T, (1.0, 5.0), "end") == pytest.approx(10.0, rel=1e-12)
    assert curves.window_statistic(T, 2 * T, (1.0, 5.0), "rate") == pytest.approx(2.0, rel=1e-12)
    assert curves.window_statistic(T, T ** 2, (0.0, 3.0), "mean") == pytest.approx(3.0, abs=4e-5)
    # A window whose ends fall between samples: the ends are interpolated, not dropped.
    assert curves.window_statistic(T, 2 * T, (1.005, 4.995), "mean") == pytest.approx(6.0, rel=1e-12)


def test_a_window_the_run_does_not_cover_or_an_eroded_probe_cannot_be_evaluated():
    with pytest.raises(ValueError, match="covers"):
        curves.window_statistic(T, T, (10.0, 20.0), "mean")
    y = T.copy()
    y[300] = np.nan
    with pytest.raises(ValueError, match="not finite"):
        curves.window_statistic(T, y, (2.0, 4.0), "mean")


def test_the_scale_is_the_references_size_over_the_window():
    """window_peak: max |y| over the window (a curve crossing zero keeps its size); for a rate
    the largest change from the window's start, per µs."""
    y = np.sin(T)
    assert curves.window_scale(T, y, (0.0, 2 * math.pi), "mean") == pytest.approx(1.0, abs=1e-4)
    assert curves.window_scale(T, 3 * T, (2.0, 4.0), "rate") == pytest.approx(3.0, rel=1e-12)


def _run(method, spacing, frame, t_reached=12.0):
    summary = {"method": method, "t_reached": t_reached, "status": "complete",
               **({"spacing": spacing} if method == "sph" else {"element_size": [spacing, spacing], "mode": "lagrangian"})}
    return Run(f"{method} {spacing}", method, Path(f"/nowhere/{method}{spacing}"), summary, frame, None)


def _levels(method, spacings, offset, error=lambda h: 0.0):
    """Runs whose p8.vr is 50 m/s + `offset` (a relative shift) + a first-order error in h, the
    other columns of the declared quantities likewise (the shapes the windows read)."""
    out = []
    for h in spacings:
        base = {"p8.vr": 0.005 * (1 + offset) * (1 - np.exp(-T)) + error(h),
                "p8.ur": 0.005 * (1 + offset) * T + error(h), "p8.p": 0.01 * np.exp(-T) * (1 + offset) + error(h)}
        out.append(_run(method, h, pd.DataFrame({"t": T, **base})))
    return out


TOL = load_tolerances()
WINDOW = curves.Window("1-5", 1.0, 5.0, "lagrangian", "")
SETTINGS = TOL["convergence"]


@pytest.mark.parametrize("offset, want", [(0.0, "PASS"), (0.2, "FAIL")])
def test_a_family_on_the_reference_passes_and_one_off_by_a_fifth_fails(offset, want):
    """SPH levels with a first-order error 0.1·h (cm/µs, h in cm: at most 0.4 m/s of a 50 m/s
    curve) against FEM levels with the same: on the reference they PASS (|E| + U_val within
    5 %); shifted by 20 %, far outside any U_val, they FAIL."""
    fem = _levels("fem", [0.0025, 0.005, 0.01], 0.0, lambda h: 0.1 * h * 1e-3)
    sph = _levels("sph", [0.0027, 0.0054, 0.0109], offset, lambda h: 0.1 * h * 1e-3)
    r = curves.judge(curves.Quantity("p8", "vr", "mean"), WINDOW, sph, fem, SETTINGS, 0.05)
    assert r.status == want, r.detail
    # E is relative to the reference's peak over the window, so a 20 % shift of the curve is
    # 20 % of its mean over the peak: 0.2 × 0.917.
    curve = 1 - np.exp(-T)
    share = curves.window_statistic(T, curve, WINDOW.span, "mean") / curves.window_scale(T, curve, WINDOW.span, "mean")
    assert r.E == pytest.approx(offset * share, abs=2e-3) and r.U_val < 0.01
    if want == "PASS":
        assert abs(r.E) + r.U_val <= 0.05
    else:
        assert abs(r.E) - r.U_val > 0.05


def test_fewer_levels_than_declared_are_not_run_and_a_zero_reference_is_not_a_quantity():
    fem = _levels("fem", [0.005, 0.01], 0.0)
    sph = _levels("sph", [0.0054, 0.0109, 0.022], 0.0)
    assert curves.judge(curves.Quantity("p8", "vr", "mean"), WINDOW, sph, fem, SETTINGS, 0.05).status == "NOT RUN"
    fem = _levels("fem", [0.0025, 0.005, 0.01], 0.0)
    for run in fem + sph:
        run.history["outer.mass"] = 0.0
    r = curves.judge(curves.Quantity("", "outer.mass", "rate"), WINDOW, sph, fem, SETTINGS, 0.05, signal_floor=1e-3)
    assert r.status == "NOT EVALUATED" and "signal" in r.detail


def test_the_ring_quantity_reads_the_fem_point():
    """p8.ring is the SPH's ring mean and the FEM's point (axisymmetric by construction)."""
    q = curves.Quantity("p8.ring", "ur", "end")
    assert q.column_of(_run("sph", 0.01, None)) == "p8.ring.ur" and q.column_of(_run("fem", 0.01, None)) == "p8.ur"
    assert q.id(WINDOW) == "curve.p8.ring.ur.end@1-5"


def test_the_declared_windows_resolve_the_lagrangian_end_and_t_ref():
    """tolerances.toml [curves]: 'lagrangian_end' is the earliest end of the Lagrangian levels,
    't_ref' the declared horizon; a window the resolution leaves empty is dropped."""
    lag = [_run("fem", 0.005, None, 19.4), _run("fem", 0.01, None, 20.1)]
    wins = {w.id: w for w in curves.windows(TOL, lag)}
    assert wins["10.95-tL"].span == (10.95, 19.4) and wins["tL-tref"].span == (19.4, TOL["curves"]["t_ref"])
    assert wins["tL-tref"].reference == "ale"
    early = [_run("fem", 0.01, None, 10.95)]
    assert "10.95-tL" not in {w.id for w in curves.windows(TOL, early)}


def test_sprague_geers_is_not_measured_where_the_reference_has_no_signal():
    """M is a ratio to the reference's size: in a window the reference's signal has not reached
    (below signal_floor of its largest) there is no M, as there is no validation quantity; where
    the signal is, a curve 10 % larger has M = +0.10."""
    t = np.linspace(0.0, 12.0, 1201)
    # Nothing before 1 µs but round-off (1e-9 of the signal), as a probe the wave has not reached.
    arrival = np.where(t > 1.0, 1.0 - np.exp(-(t - 1.0)), 1e-9 * np.sin(7 * t))

    def runs(method, spacings, factor):
        return [_run(method, h, pd.DataFrame({"t": t, "p2_L12.p": 0.01 * factor * arrival})) for h in spacings]
    family = curves.Family("SPH", [runs("sph", [0.0054, 0.0109, 0.022], 1.1)])
    reference = curves.Reference(runs("fem", [0.0025, 0.005, 0.01], 1.0), [])
    rows = [r for r in curves.sprague_geers_rows(family, reference, TOL) if r["column"] == "p2_L12.p"]
    assert rows and {r["window"] for r in rows}.isdisjoint({"impact"})
    assert all(r["M"] == pytest.approx(0.10, abs=1e-3) for r in rows if r["window"] == "1-5")
