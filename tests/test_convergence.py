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


def test_uneven_ratios_recover_the_order_of_a_power_law():
    # f(h) = 2 − 0.5 h^1.5 on h = 1, 1.9, 4: Celik's fixed point returns 1.5 exactly
    # (to the iteration's convergence, 1e-9), where the constant-ratio formula would not.
    from comparisons.convergence import observed_order_uneven
    h = (1.0, 1.9, 4.0)
    f = [2 - 0.5 * x**1.5 for x in h]
    assert observed_order_uneven(*f, h[1] / h[0], h[2] / h[1]) == pytest.approx(1.5, rel=1e-9)


def test_convergence_extrapolates_a_power_law_to_its_limit():
    # Exact power law with p = 1.5 (inside the bounds): the Richardson extrapolate is the
    # h → 0 limit 2.0 to round-off; two levels fall back to the assumed order and Fs = 3.
    from comparisons.convergence import convergence
    h = [0.5, 1.0, 2.0]
    f = [2 - 0.5 * x**1.5 for x in h]
    c = convergence(h, f)
    assert c.order == pytest.approx(1.5, rel=1e-9)
    assert c.extrapolate == pytest.approx(2.0, rel=1e-12)
    two = convergence(h[:2], f[:2], assumed_order=1.0)
    assert two.order is None and two.order_used == 1.0
    assert two.gci == pytest.approx(3.0 * abs((f[1] - f[0]) / f[0]), rel=1e-12)
