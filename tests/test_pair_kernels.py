"""The pair kernels (sph/rates.py, sph/axisymmetric.py: row-loop skeletons calling the physics of
sph/pair_terms.py, design §2.2, §4, §4.8, §4.9) against the equations written out plainly: one
Python loop over the pairs, each term as the design and the kernels' docstrings state it, no
blocks, no row scratch, no vectorised selects. Every scheme option and both geometries, with
images that receive nothing (3D wall ghosts; r–z axis and wall images).

Tolerance: the kernels sum the same terms in another order (per block, then block by block), so
the two agree to round-off of the sums: 1e-11 of the largest |value| of each output (a few
hundred terms of one sign at most, 1e-16 each)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from sph.axisymmetric import rz_continuity_and_heating_rates, rz_momentum_rate
from sph.kernels import kernel_dwdr_2d_inv, kernel_dwdr_inv
from sph.neighbours import build_cells, neighbour_list
from sph.pair_terms import PairScheme
from sph.rates import continuity_and_heating_rates, momentum_rate

from .test_dissipation import _cloud as dissipation_cloud

ROUND_OFF = 1e-11


def _cloud(rz, n_real=220, n_images=40, seed=3):
    """test_dissipation's jittered cloud (pressures of both signs, so the wall pairs' tension rule
    acts), with per-particle α, β, whose last `n_images` rows are images: they give to the real
    ones and receive nothing."""
    x, v, m, rho, p, c, h, _, _ = dissipation_cloud(n=n_real + n_images, seed=seed, rz=rz)
    rng = np.random.default_rng(seed)
    alpha = 0.5 + rng.random(len(m))
    beta = 1.0 + rng.random(len(m))
    reach = 2.0 * h.max()
    origin, dims, cell_start, order = build_cells(x, reach)
    start, index = neighbour_list(x, h, n_real, reach, origin, dims, cell_start, order)
    return x, v, m, rho, p, c, h, alpha, beta, start, index, rng


def _pairs(start, index):
    for i in range(len(start) - 1):
        for s in range(start[i], start[i + 1]):
            yield i, index[s]


def _monaghan(vdotx, hbar, r2, eta2, c, rho, alpha, beta, i, j):
    mu = hbar * min(vdotx, 0.0) / (r2 + eta2 * hbar ** 2)
    cbar, rhobar = (c[i] + c[j]) / 2, (rho[i] + rho[j]) / 2
    return (-(alpha[i] + alpha[j]) / 2 * cbar * mu + (beta[i] + beta[j]) / 2 * mu ** 2) / rhobar, mu


def _riemann(vdotx, r, hbar, r2, eta2, rho, c, i, j, eta):
    """Zhang, Hu & Adams' Π, μ and limiter β (design §4.9)."""
    du = -vdotx / r
    zi, zj = rho[i] * c[i], rho[j] * c[j]
    limiter = min(eta * max(du, 0.0) * (rho[i] + rho[j]) / (zi + zj), 1.0)
    pi_ = 2 * zi * zj / (zi + zj) * limiter * du / (rho[i] * rho[j])
    return pi_, hbar * min(vdotx, 0.0) / (r2 + eta2 * hbar ** 2), limiter


SCHEMES = [
    PairScheme(viscosity=0.0),
    PairScheme(viscosity=0.02, want_curl=True),
    PairScheme(viscosity=0.02, wall_pulls=True),
    PairScheme(viscosity=0.02, squared=False),
    PairScheme(viscosity=0.02, riemann=True, volume_form=True, riemann_eta=2.0, n_chunks=3),
    PairScheme(viscosity=0.02, delta=0.1, volume_form=True, n_chunks=1),
    PairScheme(viscosity=0.02, delta=0.1, volume_form=True, wall_pulls=True, want_curl=True),
]


def _close(found, expected):
    scale = np.abs(expected).max()
    assert scale > 0.0
    np.testing.assert_allclose(found, expected, rtol=0.0, atol=ROUND_OFF * scale)


@pytest.mark.parametrize("scheme", SCHEMES, ids=lambda s: repr(s)[11:-1])
def test_3d_kernels_equal_the_equations_written_out(scheme):
    x, v, m, rho, p, c, h, alpha, beta, start, index, rng = _cloud(rz=False)
    n_real = len(start) - 1
    if scheme.riemann:
        alpha, beta = 0 * alpha, 0 * beta              # the Riemann solver takes no Monaghan Π
    grad_rho = rng.standard_normal((len(m), 3)) if scheme.delta else np.zeros((0, 3))
    diffusing = scheme.riemann or scheme.delta > 0
    power = 2 if scheme.squared else 1
    acc, wall_az, mu_max = (np.zeros((n_real, 3)), np.zeros(n_real), np.zeros(n_real))
    rho_dot, rho_dot_wall, heat, curl_v, diff = (np.zeros(n_real), np.zeros(n_real), np.zeros(n_real),
                                                 np.zeros((n_real, 3)), np.zeros(n_real))
    weight = m / rho if diffusing else m
    for i, j in _pairs(start, index):
        d = x[i] - x[j]
        r2 = d @ d
        r = math.sqrt(r2)
        hbar = (h[i] + h[j]) / 2
        dwdr = kernel_dwdr_inv(r / hbar, 1.0 / hbar, scheme.kernel_id)
        if dwdr == 0.0 or r == 0.0:
            continue
        grad = dwdr / r * d                            # ∇_I W_IJ
        dv = v[i] - v[j]
        vdotx = dv @ d
        wall_pair = j >= n_real and not scheme.wall_pulls
        pi, pj = (max(p[i], 0.0), max(p[j], 0.0)) if wall_pair else (p[i], p[j])
        if scheme.volume_form:
            pressure = (pi + pj) / (rho[i] * rho[j])
        else:
            pressure = pi / rho[i] ** power + pj / rho[j] ** power
        visc, mu = _monaghan(vdotx, hbar, r2, scheme.eta2, c, rho, alpha, beta, i, j)
        if scheme.riemann:
            visc, mu, limiter = _riemann(vdotx, r, hbar, r2, scheme.eta2, rho, c, i, j, scheme.riemann_eta)
        k_morris = 2 * scheme.viscosity / (rho[i] * rho[j]) * (d @ grad) / (r2 + scheme.eta2 * hbar ** 2)
        force = -(pressure + visc) * grad + k_morris * dv          # per unit partner mass
        heat_pair = 0.5 * visc * (dv @ grad) - 0.5 * k_morris * (dv @ dv)
        if scheme.riemann:
            z_mean = (rho[i] * c[i] + rho[j] * c[j]) / 2
            t_diff = (p[i] - p[j]) / z_mean * limiter ** 2 * dwdr
        elif scheme.delta:
            psi = 2 * (rho[j] - rho[i]) * (-d) / r2 - (grad_rho[i] + grad_rho[j])
            t_diff = scheme.delta * hbar * (c[i] + c[j]) / 2 * (psi @ grad)
        acc[i] += m[j] * force
        rho_dot[i] += weight[j] * (dv @ grad)
        heat[i] += m[j] * heat_pair
        curl_v[i] += m[j] * np.cross(dv, grad)
        mu_max[i] = max(mu_max[i], abs(mu))
        if diffusing:
            diff[i] += weight[j] * t_diff
        if j >= n_real:
            wall_az[i] += m[j] * force[2]
            rho_dot_wall[i] += weight[j] * (dv @ grad)
        else:
            acc[j] -= m[i] * force
            rho_dot[j] += weight[i] * (dv @ grad)
            heat[j] += m[i] * heat_pair
            curl_v[j] += m[i] * np.cross(dv, grad)
            mu_max[j] = max(mu_max[j], abs(mu))
            if diffusing:
                diff[j] -= weight[i] * t_diff
    if diffusing:
        rho_dot, rho_dot_wall = rho_dot * rho[:n_real], rho_dot_wall * rho[:n_real]
    if scheme.riemann:
        diff = diff * rho[:n_real]
    found = momentum_rate(x, v, m, rho, p, c, h, alpha, beta, n_real, start, index, scheme)
    for got, want in zip(found, (acc, wall_az, mu_max)):
        _close(got, want)
    found = continuity_and_heating_rates(x, v, m, rho, p, c, h, alpha, beta, n_real, start, index, scheme, grad_rho)
    curl = np.linalg.norm(curl_v, axis=1) / rho[:n_real] if scheme.want_curl else np.zeros(n_real)
    for got, want in zip(found, (rho_dot, rho_dot_wall, heat, curl, diff)):
        if np.abs(want).max() > 0.0:
            _close(got, want)
        else:
            assert np.abs(got).max() == 0.0     # a rate the scheme does not ask for is zero


@pytest.mark.parametrize("scheme", SCHEMES, ids=lambda s: repr(s)[11:-1])
def test_rz_kernels_equal_the_equations_written_out(scheme):
    x, v, area_from_m, rho, p, c, h, alpha, beta, start, index, rng = _cloud(rz=True)
    n_real = len(start) - 1
    n_axis = 15                                    # images n_real..n_real+14 are the axis's (no wall rule)
    wall_from = n_real + n_axis
    if scheme.riemann:
        alpha, beta = 0 * alpha, 0 * beta
    area = area_from_m / rho
    r_mass = x[:, 0] * (1.0 + 0.02 * rng.standard_normal(len(area)))      # r̃ near r
    grad_rho = rng.standard_normal((len(area), 3)) if scheme.delta else np.zeros((0, 3))
    grad_rho[:, 1] = 0.0 if scheme.delta else grad_rho[:, 1]
    diffusing = scheme.riemann or scheme.delta > 0
    s_of = 1.0 / (r_mass * rho)                    # 2πA/m
    acc, wall_az, mu_max = np.zeros((n_real, 3)), np.zeros(n_real), np.zeros(n_real)
    d_plane, d_wall, heat, curl, dvr, diff = (np.zeros(n_real) for _ in range(6))
    for i, j in _pairs(start, index):
        dr, dz = x[i, 0] - x[j, 0], x[i, 2] - x[j, 2]
        r2 = dr * dr + dz * dz
        r = math.sqrt(r2)
        hbar = (h[i] + h[j]) / 2
        g = kernel_dwdr_2d_inv(r / hbar, 1.0 / hbar, scheme.kernel_id) / r          # ∇W = g x_IJ
        dvr_, dvz_ = v[i, 0] - v[j, 0], v[i, 2] - v[j, 2]
        vdotx = dvr_ * dr + dvz_ * dz
        pulls = j < wall_from or scheme.wall_pulls
        pi, pj = (p[i], p[j]) if pulls else (max(p[i], 0.0), max(p[j], 0.0))
        rbar = (r_mass[i] + r_mass[j]) / 2
        visc, mu = _monaghan(vdotx, hbar, r2, scheme.eta2, c, rho, alpha, beta, i, j)
        if scheme.riemann:
            visc, mu, limiter = _riemann(vdotx, r, hbar, r2, scheme.eta2, rho, c, i, j, scheme.riemann_eta)
        # Per 2π A_I A_J (sph/axisymmetric.py's module docstring).
        k_morris = rbar * 2 * scheme.viscosity * g * r2 / (r2 + scheme.eta2 * hbar ** 2)
        coef = -(r_mass[i] * pi + r_mass[j] * pj + rbar * rho[i] * rho[j] * visc) * g
        force = np.array([coef * dr + k_morris * dvr_, coef * dz + k_morris * dvz_])
        compression = vdotx * g
        heat_pair = 0.5 * rbar * rho[i] * rho[j] * visc * compression - 0.5 * k_morris * (dvr_ ** 2 + dvz_ ** 2)
        if scheme.riemann:
            t_diff = (p[i] - p[j]) / ((rho[i] * c[i] + rho[j] * c[j]) / 2) * limiter ** 2 * g * r
        elif scheme.delta:
            psi_grad = -2 * (rho[j] - rho[i]) * g - g * ((grad_rho[i, 0] + grad_rho[j, 0]) * dr
                                                         + (grad_rho[i, 2] + grad_rho[j, 2]) * dz)
            t_diff = scheme.delta * hbar * (c[i] + c[j]) / 2 * rbar * psi_grad
        # I receives; so does J when it is real (an image gives only). The force and the
        # diffusion are antisymmetric (sign −1 for J), the rest symmetric.
        for a, b, sign in [(i, j, 1.0)] + ([(j, i, -1.0)] if j < n_real else []):
            acc[a, [0, 2]] += sign * s_of[a] * area[b] * force
            d_plane[a] += area[b] * compression
            heat[a] += area[b] * heat_pair * s_of[a]
            curl[a] += area[b] * (dvz_ * dr - dvr_ * dz) * g
            dvr[a] += area[b] * (-dvr_ * dr * g)
            mu_max[a] = max(mu_max[a], abs(mu) if g != 0.0 else 0.0)
            if diffusing:
                diff[a] += sign * area[b] * t_diff
        if j >= wall_from:
            wall_az[i] += s_of[i] * area[j] * force[1]
            d_wall[i] += area[j] * compression
    real = slice(0, n_real)
    ri = x[real, 0]
    acc[:, 0] += p[real] / (rho[real] * ri) - scheme.viscosity * v[real, 0] / (rho[real] * ri ** 2)
    hoop = v[real, 0] / ri
    heat += scheme.viscosity * v[real, 0] ** 2 / (rho[real] * ri ** 2)
    rho_dot = rho[real] * (d_plane - hoop)
    diffusion = rho[real] * diff if scheme.riemann else (diff / r_mass[real] if scheme.delta else 0 * diff)
    found = rz_momentum_rate(x, v, area, r_mass, rho, p, c, h, alpha, beta, n_real, n_axis, start, index, scheme)
    for got, want in zip(found, (acc, wall_az, mu_max)):
        _close(got, want)
    found = rz_continuity_and_heating_rates(x, v, area, r_mass, rho, p, c, h, alpha, beta, n_real, n_axis, start,
                                            index, scheme, grad_rho)
    for got, want in zip(found, (rho_dot, rho[real] * d_wall, hoop, heat, np.abs(curl), diffusion)):
        if np.abs(want).max() > 0.0:
            _close(got, want)
        else:
            assert np.abs(got).max() == 0.0
