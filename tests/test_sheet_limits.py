"""The impinging sheet's analytic limits (comparisons/analyses/sheet_limits.py, design §6): the
window the quasi-steady jet feeds, computed from the case; each limit's value and allowance;
verdicts on synthetic levels whose convergence is known."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from comparisons.analyses.sheet_limits import analytic, judge, quasi_steady_window, record_value
from comparisons.vv.runs import Run
from comparisons.vv.validation import FAIL, INCONCLUSIVE, PASS
from impact.case import load_case

PAPER = Path(__file__).resolve().parents[1] / "cases" / "paper.toml"
T = np.linspace(0.0, 90.0, 901)


def test_the_quasi_steady_window_follows_from_the_case():
    """Paper case (R = 0.24 cm, H = 0.75 cm, u0 = 0.01 cm/µs): material leaves the turning region
    from R/u0 = 24 µs until the column is 2R long, (H − 2R)/u0 = 27 µs, and reaches 2R R/u0 = 24 µs
    later: 48–51 µs. A column of 10 R: 48–216 µs. A column shorter than 3R has no such window."""
    case = load_case(PAPER)
    assert quasi_steady_window(case, 1.0, 2.0) == pytest.approx((48.0, 51.0))
    tall = load_case(PAPER, {"geometry.height": "2.4 cm"})
    assert quasi_steady_window(tall, 1.0, 2.0) == pytest.approx((48.0, 216.0))
    short = load_case(PAPER, {"geometry.height": "0.6 cm"})
    assert quasi_steady_window(short, 1.0, 2.0) is None


def test_the_limits_and_their_allowances():
    """h = R²/(2·2R) = R/4 = 0.06 cm and u0, each ± R⁴/(2(2R)⁴) = 1/32; the front 0 with the viscous
    2μΔt/(ρ(2R)²) = 2·1.18e-8·45/(2.5·0.2304) = 1.84e-6 (μ = 1.18 mPa·s in g/(cm·µs))."""
    case = load_case(PAPER)
    assert analytic("thickness_2R", case) == pytest.approx((0.06, 1 / 32, 0.06))
    assert analytic("speed_2R", case) == pytest.approx((0.01, 1 / 32, 0.01))
    exact, allowance, scale = analytic("front_acceleration", case, 45.0)
    assert exact == 0.0 and scale == pytest.approx(0.01) and allowance == pytest.approx(1.84e-6, rel=0.01)


def _run(method, spacing, columns):
    history = pd.DataFrame({"t": T, **{k: f(T) for k, f in columns.items()}})
    summary = ({"method": "sph", "spacing": spacing} if method == "sph"
               else {"method": "fem", "element_size": [spacing, spacing]})
    return Run(f"{spacing}", method, Path("."), summary, history, None)


def _levels(value, spacings=(0.016, 0.008, 0.004), c=1.0, method="sph"):
    """First-order levels of the thickness, value·(1 + c·Δ), constant in time."""
    return [_run(method, d, {"sheet.thickness_2R": lambda t, d=d: np.full(t.size, value * (1 + c * d))})
            for d in spacings]


def test_a_converged_sheet_at_the_limit_passes_and_one_thinner_by_a_third_fails():
    """Levels converging to R/4 (U_num well under 1 %): E ± U_val inside 5 % with the allowance 1/32
    in U_val, PASS. Converging to 2/3 of it (the −33 % both methods give for the paper case at
    coarse levels): FAIL, beyond the 5 % + U_val it says it would fail."""
    case = load_case(PAPER)
    row = judge(_levels(0.06), "thickness_2R", (48.0, 51.0), case, 0.05, 1.0, 3.0)
    assert row["verdict"] == PASS, row["detail"]
    assert row["U_val"] >= 1 / 32                     # the allowance is part of U_val
    thin = judge(_levels(0.04), "thickness_2R", (48.0, 51.0), case, 0.05, 1.0, 3.0)
    assert thin["verdict"] == FAIL and abs(thin["E"]) > thin["fails_beyond"]


def test_an_under_resolved_sheet_and_a_single_level_cannot_decide():
    """h = 0.06 cm < 3Δ on a finest level of 0.03 cm: under-resolved, whatever the values; one level
    has no U_num. Neither is a PASS."""
    case = load_case(PAPER)
    coarse = judge(_levels(0.06, spacings=(0.12, 0.06, 0.03)), "thickness_2R", (48.0, 51.0), case, 0.05, 1.0, 3.0)
    assert coarse["verdict"] == INCONCLUSIVE and "under-resolved" in coarse["detail"]
    one = judge(_levels(0.06, spacings=(0.004,)), "thickness_2R", (48.0, 51.0), case, 0.05, 1.0, 3.0)
    assert one["verdict"] == INCONCLUSIVE and "one level" in one["detail"]


def test_the_front_acceleration_is_zero_for_a_ballistic_front_and_a_dt_for_a_uniform_one():
    """r_f = r0 + v t gives 0 exactly; r_f = a t² gives a·(t1 − t0) (the speed over the second half
    minus over the first: a(t1 + tm) − a(tm + t0))."""
    ballistic = _run("sph", 0.01, {"shape.front_radius": lambda t: 0.3 + 0.012 * t}).history
    assert record_value(ballistic, "front_acceleration", 30.0, 75.0) == pytest.approx(0.0, abs=1e-15)
    accelerating = _run("sph", 0.01, {"shape.front_radius": lambda t: 1e-5 * t ** 2}).history
    assert record_value(accelerating, "front_acceleration", 30.0, 75.0) == pytest.approx(1e-5 * 45.0, rel=1e-9)
