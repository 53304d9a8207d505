"""The spreading flow's integrals both solvers record (impact/integrals.py): the mass and radial
momentum beyond r = 1.2 R and the radius holding 99 % of the mass, against values computed
here by sorting (the definition itself)."""
import numpy as np
import pytest

from impact.contract import HISTORY_COLUMNS, column_units
from impact.integrals import (FRONT_MASS_FRACTION, LATE_FLOW_COLUMNS, OUTER_RADIUS_FACTOR, SHEET_BAND, cylindrical,
                              history_integrals, radial_integrals)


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
    out = history_integrals(r, np.full(100, 0.3), np.ones(100), np.ones(100), np.ones(100), radius=0.24, density=2.5)
    assert {k: out[k] for k in ("outer.mass", "outer.momentum_r", "shape.front_radius")} == {
        "outer.mass": 0.0, "outer.momentum_r": 0.0, "shape.front_radius": 0.24}
    # Nothing beyond R either: no sheet yet, so no thickness, and a sheet speed of 0 (the contract's
    # cells are finite; the thickness 0 says there is no sheet).
    assert all(out[f"outer.mass_{k}R"] == 0.0 for k in (1, 2, 3))
    assert all(out[f"sheet.thickness_{k}R"] == 0.0 for k in (2, 3, 4))
    assert out["sheet.speed_2R"] == 0.0
    assert out["mass.r_mean"] == pytest.approx(0.24, rel=1e-15) and out["mass.z_cm"] == pytest.approx(0.3, rel=1e-15)
    assert OUTER_RADIUS_FACTOR > 1 and 0 < FRONT_MASS_FRACTION < 1


def _impinging_sheet(radius=0.24, density=2.5, u0=1.0, rings=4000, layers=8):
    """An impinging jet's sheet by mass conservation (design §6, "The late flow"): h(r) = R²/(2r)
    on R ≤ r ≤ 5R, as rings of width δ = 4R/rings, each split into `layers` points up its height,
    each point of mass ρ0·2πr·h(r)·δ/layers = ρ0πR²δ/layers (a constant), moving radially at u0."""
    delta = 4 * radius / rings
    r_ring = radius + delta * (np.arange(rings) + 0.5)
    h = radius ** 2 / (2 * r_ring)
    r = np.repeat(r_ring, layers)
    z = (np.tile(np.arange(layers) + 0.5, rings) / layers) * np.repeat(h, layers)
    m = np.full(r.size, density * np.pi * radius ** 2 * delta / layers)
    return r, z, np.full(r.size, u0), np.zeros(r.size), m, delta


def test_the_sheet_thickness_of_the_mass_balance_is_read_back_where_it_was_put():
    """The sheet of h = R²/(2r): the annulus estimator is exact for it (its mass per unit radius
    is constant), so the only error is the count of whole rings in the band, at most one ring of
    2·SHEET_BAND·R/δ = 500 each side: 1/250 relative. The speed in the annulus at 2R is u0 (every
    point moves at u0; a point outside the annulus at 3u0 must not count); z_cm is the mean of h/2
    weighted by equal ring masses."""
    radius = 0.24
    r, z, v_r, v_z, m, delta = _impinging_sheet(radius)
    v_r = np.where(r > 2.5 * radius, 3.0, v_r)         # the fast front, beyond the annulus 2R ± R/4
    out = history_integrals(r, z, v_r, v_z, m, radius=radius, density=2.5)
    ring_share = delta / (2 * SHEET_BAND * radius)
    for k in (2, 3, 4):
        assert out[f"sheet.thickness_{k}R"] == pytest.approx(radius / (2 * k), rel=ring_share), k
    assert out["sheet.speed_2R"] == pytest.approx(1.0, rel=1e-14)
    # Equal ring masses on R..5R: r_mean = 3R, and z_cm = mean of h/2 = R²/4 · ln 5/(4R) (to δ²).
    assert out["mass.r_mean"] == pytest.approx(3 * radius, rel=1e-12)
    assert out["mass.z_cm"] == pytest.approx(radius * np.log(5.0) / 16, rel=1e-5)
    # The mass beyond kR is (5 − k)/4 of the whole, to one ring.
    for k in (1, 2, 3):
        assert out[f"outer.mass_{k}R"] == pytest.approx((5 - k) / 4 * m.sum(), rel=delta / radius), k


def test_the_outer_masses_change_by_the_mass_that_crossed_the_cylinder():
    """Mass conservation, the flux columns' contract: points moved radially by u·dt; the mass
    beyond 2R grows by exactly the mass of the points that crossed r = 2R (and nothing else)."""
    rng = np.random.default_rng(5)
    radius = 0.24
    r = rng.uniform(0.0, 5 * radius, 20_000)
    m = rng.random(r.size)
    u = rng.uniform(0.0, 1.0, r.size)
    dt = 0.05
    zero = np.zeros(r.size)
    before = history_integrals(r, zero, u, zero, m, radius=radius, density=2.5)
    after = history_integrals(r + u * dt, zero, u, zero, m, radius=radius, density=2.5)
    crossed = (r <= 2 * radius) & (r + u * dt > 2 * radius)
    assert after["outer.mass_2R"] - before["outer.mass_2R"] == pytest.approx(m[crossed].sum(), rel=1e-12)
    assert crossed.sum() > 100


def test_the_late_flow_columns_are_in_the_record_contract_with_units():
    """Every column the integrals add is a declared history column with a unit (impact/contract.py)."""
    assert set(LATE_FLOW_COLUMNS) <= set(HISTORY_COLUMNS)
    units = column_units(LATE_FLOW_COLUMNS)
    assert units["sheet.speed_2R"] == "cm/us" and units["outer.mass_2R"] == "g" and units["mass.z_cm"] == "cm"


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
