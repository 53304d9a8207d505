"""The dissipation forms' pair terms (design §4.9), each on its own, on random particle clouds
with free surfaces on every side (no images), at a frozen state: what each term must do by
construction, to round-off."""
from __future__ import annotations

import math

import numpy as np
import pytest

from sph.axisymmetric import rz_continuity_and_heating_rates, rz_momentum_rate, rz_renormalised_density_gradient
from sph.neighbours import build_cells, neighbour_list
from sph.pair_terms import PairScheme
from sph.rates import NO_GRADIENT, continuity_and_heating_rates, momentum_rate, renormalised_density_gradient

FORMS = ("artificial_viscosity", "riemann", "delta_sph")


def _cloud(n=400, seed=1, rz=False):
    """Jittered particles in a unit box (3D) or the r–z square [1, 2] × [0, 1] (off the axis,
    so no images), varied h, ρ, p, c and velocities, and its half neighbour list."""
    rng = np.random.default_rng(seed)
    x = rng.random((n, 3))
    if rz:
        x[:, 0] += 1.0
        x[:, 1] = 0.0
    dx = (1.0 / n) ** (0.5 if rz else 1.0 / 3.0)
    h = dx * (1.2 + 0.3 * rng.random(n))
    rho = 2.5 * (1.0 + 0.05 * rng.standard_normal(n))
    p = 0.01 * rng.standard_normal(n)
    c = 0.5 * (1.0 + 0.1 * rng.random(n))
    v = 0.01 * rng.standard_normal((n, 3))
    if rz:
        v[:, 1] = 0.0
    m = rho * (dx ** 2 * 2 * math.pi * x[:, 0] if rz else dx ** 3)
    origin, dims, cell_start, order = build_cells(x, 2.0 * h.max())
    start, index = neighbour_list(x, h, n, 2.0 * h.max(), origin, dims, cell_start, order)
    return x, v, m, rho, p, c, h, start, index


def _rates(form, x, v, m, rho, p, c, h, start, index, eta=3.0):
    """(acceleration, ρ̇, heating, D) of the 3D kernels for one form (α = 1, β = 2 for the
    artificial viscosity; α = 0.02, β = 0 with δ = 0.1 for δ-SPH; none with the Riemann solver)."""
    n = len(m)
    alpha = np.full(n, {"artificial_viscosity": 1.0, "riemann": 0.0, "delta_sph": 0.02}[form])
    beta = np.full(n, 2.0 if form == "artificial_viscosity" else 0.0)
    riemann, delta = form == "riemann", 0.1 if form == "delta_sph" else 0.0
    grad = renormalised_density_gradient(x, m, rho, h, n, start, index, 0, 2) if delta else NO_GRADIENT
    scheme = PairScheme(riemann=riemann, riemann_eta=eta, delta=delta, volume_form=form != "artificial_viscosity")
    acc, _, _ = momentum_rate(x, v, m, rho, p, c, h, alpha, beta, n, start, index, scheme)
    rho_dot, _, heat, _, diff = continuity_and_heating_rates(x, v, m, rho, p, c, h, alpha, beta, n, start, index, scheme,
                                                             grad)
    return acc, rho_dot, heat, diff


@pytest.mark.parametrize("form", FORMS)
def test_each_form_conserves_momentum_and_energy_pairwise(form):
    """Σ m a = 0 and Σ m (v·a + (p/ρ²)ρ̇ + q) = 0 (the energy's work term takes the kinematic ρ̇,
    design §4.9): every pair term is antisymmetric, and each dissipative force's work is its
    heat. Relative to Σ|m a| and Σ|m v·a|, 1e-12 is round-off for 400 particles' sums."""
    x, v, m, rho, p, c, h, start, index = _cloud()
    acc, rho_dot, heat, _ = _rates(form, x, v, m, rho, p, c, h, start, index)
    ma = m[:, None] * acc
    assert np.abs(ma.sum(axis=0)).max() < 1e-12 * np.abs(ma).sum()
    power = m * (v * acc).sum(axis=1)
    internal = m * (p / rho ** 2 * rho_dot + heat)
    assert abs(power.sum() + internal.sum()) < 1e-12 * np.abs(power).sum()


def test_the_riemann_solver_dissipates_only_between_closing_pairs():
    """β = min(η·max(u_L − u_R, 0)/c̄, 1): in a uniform expansion v = εx every pair separates,
    so the Riemann solver's momentum rate is its pressure rate alone, bit for bit the one at
    rest (no Π: the pressure term does not depend on v), no heat is made and its pressure
    diffusion is zero, whatever the pressures. In the same flow reversed, every pair closes:
    the rate differs, heat is positive wherever a particle has partners, and grows with η."""
    x, _, m, rho, p, c, h, start, index = _cloud()
    eps = 1e-3
    centre = x.mean(axis=0)
    expanding = eps * (x - centre)
    acc_r, _, heat_r, diff_r = _rates("riemann", x, expanding, m, rho, p, c, h, start, index)
    n = len(m)
    at_rest, _, _, _ = _rates("riemann", x, np.zeros_like(x), m, rho, p, c, h, start, index)
    assert np.array_equal(acc_r, at_rest)
    closing, _, _, _ = _rates("riemann", x, -expanding, m, rho, p, c, h, start, index)
    assert not np.array_equal(closing, at_rest)
    assert np.abs(heat_r).max() == 0.0 and np.abs(diff_r).max() == 0.0
    _, _, heat_in, diff_in = _rates("riemann", x, -expanding, m, rho, p, c, h, start, index)
    has_partner = np.diff(start) + np.bincount(index, minlength=n)[:n] > 0
    assert (heat_in[has_partner] > 0).all() and np.abs(diff_in).max() > 0
    _, _, heat_eta, _ = _rates("riemann", x, -expanding, m, rho, p, c, h, start, index, eta=10.0)
    assert heat_eta.sum() > heat_in.sum()


@pytest.mark.parametrize("rz", [False, True], ids=["3d", "rz"])
def test_the_delta_term_vanishes_in_a_linear_density_field_and_exchanges_volume_pairwise(rz):
    """Antuono's ψ_IJ = 2(ρ_J − ρ_I)x_JI/r² − (⟨∇ρ⟩_I + ⟨∇ρ⟩_J) with the renormalised gradient:
    in ρ = ρ0(1 + g·x) the gradient is g exactly wherever L is well posed (it inverts the
    discrete moment), and every pair term between two such particles is zero, where Molteni's
    term (the gradients left out) is not. For any field the exchange is pairwise: Σ V_I D_I = 0 (3D, V = m/ρ) or
    Σ 2π r̃ A_I D_I = 0 (r–z: the ring volumes)."""
    # Enough particles that a core of the box has whole supports whose partners do too.
    x, v, m, rho, p, c, h, start, index = _cloud(n=1500 if rz else 4000, rz=rz)
    n = len(m)
    g = np.array([0.3, 0.0, -0.2]) if rz else np.array([0.3, 0.1, -0.2])
    linear = 2.5 * (1.0 + x @ g) if not rz else 2.5 * (1.0 + (x[:, 0] - 1.0) * g[0] + x[:, 2] * g[2])
    area = m / (2 * math.pi * linear * x[:, 0]) if rz else None

    def diffusion(field, with_gradient=True):
        if rz:
            grad = rz_renormalised_density_gradient(x, area, field, h, n, start, index, 0, 2)
            r_mass = m / (2 * math.pi * field * area)
            out = rz_continuity_and_heating_rates(x, v, area, r_mass, field, p, c, h, np.zeros(n), np.zeros(n), n, 0,
                                                  start, index, PairScheme(delta=0.1),
                                                  grad if with_gradient else 0 * grad)
            return grad, out[5]
        grad = renormalised_density_gradient(x, m, field, h, n, start, index, 0, 2)
        out = continuity_and_heating_rates(x, v, m, field, p, c, h, np.zeros(n), np.zeros(n), n, start, index,
                                           PairScheme(delta=0.1), grad if with_gradient else 0 * grad)
        return grad, out[4]

    grad, d_linear = diffusion(linear)
    expected = 2.5 * (g if not rz else np.array([g[0], 0.0, g[2]]))
    found = np.abs(grad).sum(axis=1) > 0               # L well posed (rates.WELL_POSED_MOMENT)
    assert found.mean() > 0.3                           # the box's interior
    assert np.abs(grad[found] - expected).max() < 1e-9 * np.abs(expected).max()
    # A particle all of whose partners have the exact gradient has every pair term zero.
    pairs_i = np.repeat(np.arange(n), np.diff(start))
    whole = found.copy()
    np.logical_and.at(whole, pairs_i, found[index])
    np.logical_and.at(whole, index, found[pairs_i])
    _, molteni = diffusion(linear, with_gradient=False)
    scale = np.abs(molteni).max()
    assert whole.sum() > 0.05 * n
    assert scale > 0 and np.abs(d_linear[whole]).max() < 1e-9 * scale
    # Pairwise volume exchange, for a random field.
    _, d_random = diffusion(rho)
    volume = (2 * math.pi * (m / (2 * math.pi * rho * area)) * area) if rz else m / rho
    assert abs((volume * d_random).sum()) < 1e-12 * np.abs(volume * d_random).sum()


def test_rz_forms_conserve_axial_momentum_and_energy_pairwise():
    """The r–z kernels carry the same pair terms with the ring weights (design §4.8, §4.9): off
    the axis and the wall, Σ m a_z = 0 and Σ m (v·a + (p/ρ²)ρ̇ + q) = 0 for each form, the hoop
    force's work against the hoop part of ρ̇ included (1e-12 relative: round-off)."""
    x, v, m, rho, p, c, h, start, index = _cloud(rz=True)
    n = len(m)
    area = m / (2 * math.pi * rho * x[:, 0])
    r_mass = x[:, 0].copy()
    for form in FORMS:
        alpha = np.full(n, {"artificial_viscosity": 1.0, "riemann": 0.0, "delta_sph": 0.02}[form])
        beta = np.full(n, 2.0 if form == "artificial_viscosity" else 0.0)
        riemann = form == "riemann"
        scheme = PairScheme(riemann=riemann)
        acc, _, _ = rz_momentum_rate(x, v, area, r_mass, rho, p, c, h, alpha, beta, n, 0, start, index, scheme)
        rho_dot, _, _, heat, _, _ = rz_continuity_and_heating_rates(x, v, area, r_mass, rho, p, c, h, alpha, beta, n, 0,
                                                                    start, index, scheme, NO_GRADIENT)
        maz = m * acc[:, 2]
        assert abs(maz.sum()) < 1e-12 * np.abs(maz).sum(), form
        power = m * (v * acc).sum(axis=1)
        internal = m * (p / rho ** 2 * rho_dot + heat)
        assert abs(power.sum() + internal.sum()) < 1e-12 * np.abs(power).sum(), form
