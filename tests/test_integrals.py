"""The spreading flow's integrals both solvers record (impact/integrals.py): the mass and radial
momentum beyond r = 1.2 R and the radius holding 99 % of the mass, against values computed
here by sorting (the definition itself)."""
import numpy as np
import pytest

from impact.integrals import FRONT_MASS_FRACTION, OUTER_RADIUS_FACTOR, cylindrical, history_integrals, radial_integrals


def _by_sorting(r, v, m, r_outer, fraction):
    order = np.argsort(r, kind="mergesort")
    k = np.searchsorted(np.cumsum(m[order]), fraction * m.sum())
    out = r > r_outer
    return m[out].sum(), (m * v)[out].sum(), r[order][k]


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_integrals_equal_their_definitions(seed):
    """Random points (uniform radii, masses and speeds): the one-pass histogram and the exact
    second pass give the sorted definition's quantile exactly (the same point), and the sums
    to round-off (1e-12 relative: two summation orders of 10⁴ positive terms)."""
    rng = np.random.default_rng(seed)
    r, m, v = rng.random(10_000), rng.random(10_000), rng.standard_normal(10_000)
    got = radial_integrals(r, v, m, 0.5, 0.99)
    want = _by_sorting(r, v, m, 0.5, 0.99)
    assert got[0] == pytest.approx(want[0], rel=1e-12) and got[1] == pytest.approx(want[1], rel=1e-12)
    assert got[2] == want[2]


def test_a_uniform_disc_holds_99_percent_of_its_mass_within_the_square_root_radius():
    """Equal masses uniform in area on a disc of radius 1: the mass within r is r², so r_f is
    √0.99 to the sampling's resolution (10⁶ points: the quantile's standard error is about
    √(0.99·0.01/10⁶)/(2·0.995) = 5e-5)."""
    rng = np.random.default_rng(7)
    r = np.sqrt(rng.random(1_000_000))
    m = np.full(r.size, 1e-6)
    _, _, r_f = radial_integrals(r, np.zeros_like(r), m, 2.0, 0.99)
    assert r_f == pytest.approx(np.sqrt(0.99), abs=3e-4)


def test_nothing_lies_beyond_the_cylinder_at_the_start_and_the_front_is_the_outer_ring():
    """A body inside r = R: no mass beyond 1.2 R; points all at one radius put r_f there."""
    r = np.full(100, 0.24)
    out = history_integrals(r, np.ones(100), np.ones(100), radius=0.24)
    assert out == {"outer.mass": 0.0, "outer.momentum_r": 0.0, "shape.front_radius": 0.24}
    assert OUTER_RADIUS_FACTOR > 1 and 0 < FRONT_MASS_FRACTION < 1


def test_cylindrical_components_of_3d_points():
    """(3, 4, z) moving with (3, 4, 0)/5·2 is at r = 5 with v_r = 2; a point on the axis has v_r = 0."""
    x = np.array([[3.0, 4.0, 1.0], [0.0, 0.0, 1.0]])
    v = np.array([[1.2, 1.6, -1.0], [1.0, 0.0, 0.0]])
    r, v_r = cylindrical(x, v)
    assert r.tolist() == [5.0, 0.0] and v_r == pytest.approx([2.0, 0.0], abs=1e-15)


def test_both_solvers_record_them(tmp_path, paper_case):
    """A short run of each solver (0.3 µs) keeps the contract's columns: nothing beyond 1.2 R yet
    (the edge moves at most u0·t ≈ 0.003 cm from R) and a front within one spacing of R."""
    import pandas as pd

    from impact.case import load_case
    from reference_fem.run import run as fem_run
    from sph.run import run as sph_run
    from tests.conftest import PAPER

    for name, runner, case in (("sph", sph_run, load_case(PAPER, {"sph.t_end": 0.3})),
                               ("fem", fem_run, load_case(PAPER, {"fem.t_end": 0.3}))):
        runner(case, tmp_path / name, quiet=True)
        h = pd.read_csv(tmp_path / name / "history.csv")
        assert (h["outer.mass"] == 0).all() and (h["outer.momentum_r"] == 0).all()
        assert (abs(h["shape.front_radius"] - paper_case.radius) <= 0.045).all()
