"""Roache's grid convergence index on a manufactured sequence."""
import pytest

from comparisons.convergence import grid_convergence_index, observed_order


def test_observed_order_and_gci_of_an_exact_power_law():
    # f(h) = 1 + 0.3 h² on h = 1, 2, 4: p = 2 exactly, extrapolate 1, GCI from the formula.
    f1, f2, f3 = 1 + 0.3, 1 + 0.3 * 4, 1 + 0.3 * 16
    p = observed_order(f1, f2, f3, 2.0)
    assert p == pytest.approx(2.0, rel=1e-12)
    assert grid_convergence_index(f1, f2, 2.0, p) == pytest.approx(1.25 * (0.9 / 1.3) / 3.0, rel=1e-12)


def test_oscillatory_sequence_has_no_order():
    with pytest.raises(ValueError, match="no monotone convergence"):
        observed_order(1.0, 1.1, 1.0, 2.0)
