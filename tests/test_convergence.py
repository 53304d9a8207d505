"""The one convergence procedure (comparisons/vv/convergence.py, README "Convergence"): each
triple classified by R = ε21/ε32, Celik's order without a hidden sign, Roache's safety
factor, no extrapolate outside the data, the least-squares fit for four levels or more.

The expected numbers are the literature's formulas evaluated by hand, or the test vectors
of the validation procedure (computed independently from the report of code ca2dff9)."""
import math
import subprocess
import sys

import pytest

from comparisons.vv.convergence import (DIVERGENT, GROWING, MONOTONE, OSCILLATORY, TWO_LEVELS, convergence,
                                     least_squares_convergence, observed_order_uneven)

from .conftest import ROOT

SPH_H = [0.01134, 0.02303, 0.04518]     # the SPH levels of the report (fine → coarse), cm
FEM_H = [0.005, 0.01, 0.02]


def test_f_equal_h_is_first_order_with_estimate_zero():
    """f = h on h = 0.01, 0.02, 0.04: R = 0.5, p = 1 exactly = p_f, so Fs = 1.25 and the
    Richardson estimate is the exact limit 0."""
    c = convergence([0.01, 0.02, 0.04], [0.01, 0.02, 0.04], formal_order=1.0)
    assert c.klass == MONOTONE and c.R == pytest.approx(0.5, rel=1e-12)
    assert c.order == pytest.approx(1.0, rel=1e-12) and c.safety == 1.25
    assert c.estimate == pytest.approx(0.0, abs=1e-15)
    assert c.uncertainty == pytest.approx(1.25 * 0.01 / (2.0 - 1.0), rel=1e-12)


def test_f_equal_h_squared_is_second_order_for_a_second_order_scheme():
    c = convergence([0.01, 0.02, 0.04], [1e-4, 4e-4, 16e-4], formal_order=2.0)
    assert c.klass == MONOTONE and c.R == pytest.approx(0.25, rel=1e-12)
    assert c.order == pytest.approx(2.0, rel=1e-12) and c.safety == 1.25
    assert c.estimate == pytest.approx(0.0, abs=1e-15)


def test_f_equal_h_squared_against_a_first_order_scheme_takes_fs_3_and_p_f():
    """Order 2 observed, formal 1: not the formal order, so Fs = 3 and p = min(max(0.5, 2), 1)
    = 1: U = 3·3e-4/(2 − 1), and the estimate f1 − ε21 = 1e-4 − 3e-4."""
    c = convergence([0.01, 0.02, 0.04], [1e-4, 4e-4, 16e-4], formal_order=1.0)
    assert c.order == pytest.approx(2.0, rel=1e-12) and c.safety == 3.0 and c.order_used == 1.0
    assert c.estimate == pytest.approx(-2e-4, rel=1e-12) and c.uncertainty == pytest.approx(9e-4, rel=1e-12)


def test_f_equal_one_over_h_is_divergent_and_not_verified():
    """f = 1/h: the change doubles on each refinement (R = 2): no order, no estimate, no U
    (the old code gave order 1.000 here, from |ln|ε32/ε21||)."""
    c = convergence([0.01, 0.02, 0.04], [100.0, 50.0, 25.0])
    assert c.klass == DIVERGENT and c.R == pytest.approx(2.0) and not c.verified
    assert c.order is None and c.estimate is None and c.uncertainty is None


def test_alternating_levels_are_oscillatory_with_the_fine_value_and_half_the_range():
    c = convergence([0.01, 0.02, 0.04], [1.0, 1.2, 0.9])
    assert c.klass == OSCILLATORY and c.R < 0
    assert c.estimate == 1.0 and c.uncertainty == pytest.approx(0.15, rel=1e-12)


def test_uneven_ratios_recover_the_exponent_of_an_exact_power_law():
    """f = 2 + 0.3 h^1.5 on h = 1, 1.97, 3.9997 (ratios 1.97 and 2.03): Celik's iteration
    gives p = 1.5 to round-off; the same law on even ratios, the closed form."""
    for h in ([1.0, 1.97, 1.97 * 2.03], [1.0, 2.0, 4.0]):
        f = [2.0 + 0.3 * x ** 1.5 for x in h]
        assert observed_order_uneven(*f, h[1] / h[0], h[2] / h[1]) == pytest.approx(1.5, rel=1e-10)
        c = convergence(h, f, formal_order=1.5)
        assert c.safety == 1.25 and c.estimate == pytest.approx(2.0, rel=1e-10)


def test_the_order_keeps_its_sign():
    """An oscillatory triple has no observed order: the iteration refuses it (the old code
    turned it positive with |ln|·||)."""
    with pytest.raises(ValueError, match="not monotone convergent"):
        observed_order_uneven(1.0, 1.2, 0.9, 2.0, 2.0)


# The test vectors of ../shared/VV.md: (h, f fine → coarse, class, R, p_obs, Fs, estimate, U
# relative to the fine value). Each is the report's row named. The FEM plateau's levels
# (R = −3: the change grows while its sign alternates) are "not verified" under VV.md's
# growing-oscillation rule, which the table's older class column predates.
VECTORS = [
    ("SPH plateau", SPH_H, [1.369, 1.516, 1.582], DIVERGENT, 2.227, None, None, None, None),
    ("SPH p8 u_r", SPH_H, [0.05766, 0.06467, 0.05626], OSCILLATORY, -0.834, None, None, 0.05766, 0.07293),
    ("SPH p8 mean v_r", SPH_H, [65.77, 64.68, 55.67], MONOTONE, 0.121, 3.155, 3.0, 66.83, 0.0482),
    ("SPH ring-mean u_r", SPH_H, [0.06298, 0.06147, 0.05220], MONOTONE, 0.163, 2.718, 3.0, 0.06445, 0.0698),
    ("FEM p8 u_r", FEM_H, [0.06138, 0.06209, 0.06385], MONOTONE, 0.403, 1.310, 3.0, 0.06067, 0.0347),
    ("FEM p8 mean v_r", FEM_H, [70.58, 70.91, 72.01], MONOTONE, 0.300, 1.737, 3.0, 70.25, 0.0140),
    ("FEM plateau", FEM_H, [1.379, 1.376, 1.377], GROWING, -3.000, None, None, None, None),
]


@pytest.mark.parametrize("name, h, f, klass, R, p, fs, estimate, rel_u", VECTORS, ids=[v[0] for v in VECTORS])
def test_the_validation_procedures_vectors(name, h, f, klass, R, p, fs, estimate, rel_u):
    """Tolerances: the vectors are printed to 3–4 significant figures (half a unit of the
    third is up to 1.2e-3 of these values), so 2e-3 relative."""
    c = convergence(h, f, formal_order=1.0)
    assert c.klass == klass and c.R == pytest.approx(R, rel=2e-3)
    if p is None:
        assert c.order is None
    else:
        assert c.order == pytest.approx(p, rel=2e-3) and c.safety == fs
    if estimate is None:
        assert not c.verified
    else:
        assert c.estimate == pytest.approx(estimate, rel=2e-3)
        assert c.relative_uncertainty == pytest.approx(rel_u, rel=2e-3)
        assert c.uncertainty >= 0


def test_vv_vectors_f_h_and_one_over_h():
    """VV.md's analytic vectors: f = h and f = h² (p_f = 2) are convergent with their exact order,
    Fs = 1.25 and the estimate 0; f = 1/h is divergent (R = 2)."""
    h = [0.01, 0.02, 0.04]
    for f, p_f, R in (([0.01, 0.02, 0.04], 1.0, 0.5), ([1e-4, 4e-4, 16e-4], 2.0, 0.25)):
        c = convergence(h, f, formal_order=p_f)
        assert (c.klass, c.safety) == (MONOTONE, 1.25) and c.R == pytest.approx(R, rel=1e-12)
        assert c.order == pytest.approx(p_f, rel=1e-12) and c.estimate == pytest.approx(0.0, abs=1e-15)
    c = convergence(h, [100.0, 50.0, 25.0])
    assert c.klass == DIVERGENT and c.R == pytest.approx(2.0, rel=1e-12) and not c.verified


def test_an_oscillation_that_grows_is_not_verified():
    """R < −1 (VV.md): 1.0, 1.2, 1.1 has ε21 = 0.2, ε32 = −0.1, R = −2: the change grows while
    its sign alternates, so no value or U comes out of it; R = −0.5 (1.0, 1.1, 0.9) is an
    oscillation that shrinks and keeps its half-range U."""
    c = convergence([0.01, 0.02, 0.04], [1.0, 1.2, 1.1])
    assert c.klass == GROWING and c.R == pytest.approx(-2.0) and not c.verified and c.uncertainty is None
    c = convergence([0.01, 0.02, 0.04], [1.0, 1.1, 0.9])
    assert c.klass == OSCILLATORY and c.uncertainty == pytest.approx(0.1, rel=1e-12)


def test_two_equal_finest_levels_take_their_uncertainty_from_the_range():
    """R = 0 with a coarser level unlike them (VV.md): U is the range of every level, never 0
    unless all are equal (the old code gave U = 0 here)."""
    c = convergence([0.01, 0.02, 0.04], [1.0, 1.0, 1.3])
    assert c.R == 0.0 and c.estimate == 1.0 and c.uncertainty == pytest.approx(0.3, rel=1e-12)
    c = convergence([0.01, 0.02, 0.04], [1.0, 1.0, 1.0])
    assert c.uncertainty == 0.0


def test_least_squares_data_range_is_per_interval_and_the_fit_weighted():
    """Eça & Hoekstra (VV.md) on five levels f = 2 + h + noise: Δ = (max − min)/(n − 1), the fit
    weighted by 1/h (so the finest level's residual is the smallest), σ with n − 3 degrees of
    freedom for the free-order fit. Checked against a direct evaluation of the same formulas."""
    import numpy as np

    h = np.array([0.01, 0.02, 0.04, 0.08, 0.16])
    noise = np.array([0.0004, -0.0006, 0.0008, -0.0005, 0.0003])
    f = 2.0 + h + noise
    c = least_squares_convergence(list(h), list(f), formal_order=1.0)
    w = (1 / h) / (1 / h).sum()
    x = h / h[0]
    A = np.column_stack([np.ones(5), x ** c.order_used])
    coef, *_ = np.linalg.lstsq(A * np.sqrt(w)[:, None], f * np.sqrt(w), rcond=None)
    resid = f - A @ coef
    k = 3 if c.order_used == c.order else 2
    sigma = np.sqrt(5 * (w * resid ** 2).sum() / (5 - k))
    delta = (f.max() - f.min()) / 4
    assert sigma < delta and c.safety == 1.25     # order in [0.5, 2.1) with σ < Δ
    want = 1.25 * abs(coef[0] - f[0]) + sigma + abs(f[0] - (coef[0] + coef[1]))
    assert c.uncertainty == pytest.approx(want, rel=1e-6) and c.estimate == pytest.approx(coef[0], rel=1e-9)
    assert c.estimate == pytest.approx(2.0, abs=2e-3)       # the exact limit, to the noise's size


def test_no_estimate_lies_outside_what_the_data_allow():
    """The old extrapolates below all levels (SPH p8 u_r 0.0509 cm from oscillatory levels)
    are gone: an oscillatory estimate is the fine value itself."""
    c = convergence(SPH_H, [0.05766, 0.06467, 0.05626])
    assert min(c.values) <= c.estimate <= max(c.values)


def test_two_levels_take_fs_3_and_the_formal_order():
    c = convergence([0.01, 0.02], [1.0, 1.1], formal_order=1.0)
    assert c.klass == TWO_LEVELS and c.estimate == 1.0 and c.uncertainty == pytest.approx(0.3, rel=1e-12)


def test_four_levels_fit_an_exact_power_law():
    """f = 3 + 0.2 h on four levels: the least-squares fit finds p = 1 and the limit 3 (to
    the optimiser's tolerance), σ = 0, and so U = Fs·ε = 1.25·|f0 − f1| = 1.25·0.002."""
    h = [0.01, 0.02, 0.04, 0.08]
    c = convergence(h, [3.0 + 0.2 * x for x in h], formal_order=1.0)
    assert c.klass == MONOTONE and c.order == pytest.approx(1.0, abs=1e-6) and c.safety == 1.25
    assert c.estimate == pytest.approx(3.0, abs=1e-8) and c.uncertainty == pytest.approx(1.25 * 0.002, rel=1e-5)


def test_four_levels_that_diverge_are_not_verified():
    h = [0.01, 0.02, 0.04, 0.08]
    assert not convergence(h, [1.0 / x for x in h]).verified


def test_the_command_line_takes_levels_and_exits_0_for_any_class():
    """`--level SPACING:VALUE ...`: the divergent SPH plateau prints its class and exit 0; a
    malformed level is exit 2."""
    args = [f"--level={h}:{v}" for h, v in zip(SPH_H, [1.369, 1.516, 1.582])]
    res = subprocess.run([sys.executable, "-m", "comparisons.vv.convergence", *args], cwd=ROOT, capture_output=True,
                         text=True)
    assert res.returncode == 0 and "class: divergent (R = 2.227)" in res.stdout and "not verified" in res.stdout
    bad = subprocess.run([sys.executable, "-m", "comparisons.vv.convergence", "--level", "0.01"], cwd=ROOT,
                         capture_output=True, text=True)
    assert bad.returncode == 2
    assert math.isfinite(convergence(SPH_H, [65.77, 64.68, 55.67]).uncertainty)
