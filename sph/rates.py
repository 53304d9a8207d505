"""The SPH rate equations (SPEC §2, §4) as Numba kernels: the momentum rate, and the
continuity and heating rates in one pass (they share every pair quantity).

All kernels run in gather form over the real particles I < n_real; partners J come from the
CSR neighbour list and may be wall ghosts (J ≥ n_real). Pair quantities use h̄ = (h_I+h_J)/2.
Arrays are plain: position x (M,3), velocity v (M,3), mass m, density rho, pressure p,
sound speed c, smoothing length h, each of length M = n_real + n_ghosts.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .kernels import kernel_dwdr_inv, kernel_value_inv


@njit(cache=True, inline="always")
def artificial_viscosity(vdotx, hbar, inv_denominator, cbar, rhobar, alpha, beta):
    """Monaghan's Π_IJ (SPEC §4): (−α c̄ μ + β μ²)/ρ̄ for approaching pairs, else 0, with
    μ = h̄ v_IJ·x_IJ/(r² + η²h̄²); `inv_denominator` is 1/(r² + η²h̄²), shared with the
    physical viscosity. Returns (Π, μ); μ also enters the CFL time step.
    """
    # Written without a branch (μ = 0 for separating pairs): the sign of v·x varies from
    # pair to pair, and a mispredicted branch costs more than the arithmetic.
    mu = hbar * min(vdotx, 0.0) * inv_denominator
    return (-alpha * cbar * mu + beta * mu * mu) / rhobar, mu


@njit(cache=True, parallel=True)
def pressure_terms(p, rho):
    """p/ρ² of every particle, and with tension dropped, max(p, 0)/ρ² (for wall pairs)."""
    n = p.shape[0]
    full = np.empty(n)
    pushing = np.empty(n)
    for i in prange(n):
        inv = 1.0 / (rho[i] * rho[i])
        full[i] = p[i] * inv
        pushing[i] = max(p[i], 0.0) * inv
    return full, pushing


@njit(cache=True, inline="always")
def pair_geometry(x, h, i, j, kernel_id):
    """Separation x_I − x_J, r², r, h̄ = (h_I + h_J)/2 and dW/dr of one pair."""
    dx = x[i, 0] - x[j, 0]
    dy = x[i, 1] - x[j, 1]
    dz = x[i, 2] - x[j, 2]
    r2 = dx * dx + dy * dy + dz * dz
    r = math.sqrt(r2)
    hsum = h[i] + h[j]
    hinv = 2.0 / hsum
    return dx, dy, dz, r2, r, 0.5 * hsum, kernel_dwdr_inv(r * hinv, hinv, kernel_id)


@njit(cache=True, parallel=True)
def momentum_rate(x, v, m, rho, p, c, h, n_real, start, index, kernel_id, alpha, beta, eta2, viscosity):
    """v̇_I = −Σ_J m_J (p_I/ρ_I² + p_J/ρ_J² + Π_IJ) ∇_I W_IJ + viscous term (SPEC §2.2).

    The physical viscosity uses Morris' form Σ_J m_J (2μ)/(ρ_Iρ_J) (x_IJ·∇_I W)/(r²+η²h̄²) v_IJ.
    In pairs with a wall ghost, tensile pressure is dropped (the wall only pushes).
    `alpha`, `beta` are per-particle viscosity coefficients; a pair uses their means.
    Returns (acceleration, wall part of a_z, max |μ_IJ| per particle for the time step).
    """
    acc = np.zeros((n_real, 3))
    wall_az = np.zeros(n_real)
    mu_max = np.zeros(n_real)
    p_term, p_term_wall = pressure_terms(p, rho)
    for i in prange(n_real):
        ax = 0.0
        ay = 0.0
        az = 0.0
        waz = 0.0
        mmax = 0.0
        for s in range(start[i], start[i + 1]):
            j = index[s]
            dx, dy, dz, r2, r, hbar, dwdr = pair_geometry(x, h, i, j, kernel_id)
            if dwdr == 0.0 or r == 0.0:
                continue
            grad = dwdr / r                      # ∇_I W = grad·(x_I − x_J)
            dvx = v[i, 0] - v[j, 0]
            dvy = v[i, 1] - v[j, 1]
            dvz = v[i, 2] - v[j, 2]
            vdotx = dvx * dx + dvy * dy + dvz * dz
            ghost = j >= n_real
            if ghost:
                term = p_term_wall[i] + p_term_wall[j]
            else:
                term = p_term[i] + p_term[j]
            inv_den = 1.0 / (r2 + eta2 * hbar * hbar)
            visc, mu = artificial_viscosity(vdotx, hbar, inv_den, 0.5 * (c[i] + c[j]),
                                            0.5 * (rho[i] + rho[j]), 0.5 * (alpha[i] + alpha[j]),
                                            0.5 * (beta[i] + beta[j]))
            mmax = max(mmax, abs(mu))
            coef = -m[j] * (term + visc) * grad
            fx = coef * dx
            fy = coef * dy
            fz = coef * dz
            if viscosity > 0.0:
                k = 2.0 * m[j] * viscosity / (rho[i] * rho[j]) * (dwdr * r) * inv_den
                fx += k * dvx
                fy += k * dvy
                fz += k * dvz
            ax += fx
            ay += fy
            az += fz
            if ghost:
                waz += fz
        acc[i, 0] = ax
        acc[i, 1] = ay
        acc[i, 2] = az
        wall_az[i] = waz
        mu_max[i] = mmax
    return acc, wall_az, mu_max


@njit(cache=True, parallel=True)
def continuity_and_heating_rates(x, v, m, rho, c, h, n_real, start, index, kernel_id, alpha, beta, eta2, viscosity):
    """Two rates in one pass over the pairs (they share every pair quantity):

    continuity (paper eq. 10): ρ̇_I = Σ_J m_J (v_I − v_J)·∇_I W_IJ, returned with ρ̇_wall, its
    part from wall ghosts, which the wall's unilateral rule needs apart;
    heating (SPEC §4): q_I = ½ Σ_J m_J Π_IJ v_IJ·∇_I W_IJ − ½ Σ_J K_IJ |v_IJ|², K_IJ the
    (negative) Morris coefficient of the momentum equation, so each dissipative force's work
    reappears as heat.

    The reversible part of the energy equation, ½ Σ_J m_J (p_I/ρ_I² + p_J/ρ_J²) v_IJ·∇_I W_IJ,
    sums over all particles to the same total as (p_I/ρ_I²)·ρ̇_I; the solver uses the
    latter, particle by particle, in the closed-form energy update (`integrate.energy_update`).
    """
    rho_dot = np.zeros(n_real)
    rho_dot_wall = np.zeros(n_real)
    heating = np.zeros(n_real)
    for i in prange(n_real):
        acc = 0.0
        acc_wall = 0.0
        heat = 0.0
        for s in range(start[i], start[i + 1]):
            j = index[s]
            dx, dy, dz, r2, r, hbar, dwdr = pair_geometry(x, h, i, j, kernel_id)
            if dwdr == 0.0 or r == 0.0:
                continue
            dvx = v[i, 0] - v[j, 0]
            dvy = v[i, 1] - v[j, 1]
            dvz = v[i, 2] - v[j, 2]
            vdotx = dvx * dx + dvy * dy + dvz * dz
            drho = m[j] * vdotx * (dwdr / r)
            acc += drho
            if j >= n_real:
                acc_wall += drho
            inv_den = 1.0 / (r2 + eta2 * hbar * hbar)
            visc, _ = artificial_viscosity(vdotx, hbar, inv_den, 0.5 * (c[i] + c[j]),
                                           0.5 * (rho[i] + rho[j]), 0.5 * (alpha[i] + alpha[j]),
                                           0.5 * (beta[i] + beta[j]))
            heat += 0.5 * visc * drho
            if viscosity > 0.0:
                k = 2.0 * m[j] * viscosity / (rho[i] * rho[j]) * (dwdr * r) * inv_den
                heat -= 0.5 * k * (dvx * dvx + dvy * dvy + dvz * dvz)
        rho_dot[i] = acc
        rho_dot_wall[i] = acc_wall
        heating[i] = heat
    return rho_dot, rho_dot_wall, heating


@njit(cache=True)
def smoothing_length_rate(h, rho, rho_dot):
    """ḣ = (h/3)∇·v = −h ρ̇/(3ρ) (SPEC §2.3), so h ∝ ρ^(−1/3)."""
    n = rho_dot.shape[0]
    out = np.empty(n)
    for i in range(n):
        out[i] = -h[i] * rho_dot[i] / (3.0 * rho[i])
    return out


@njit(cache=True, parallel=True)
def summation_density(x, m, h, n_real, start, index, kernel_id):
    """ρ_I = Σ_J m_J W_IJ including I itself (paper eq. 4), the optional density."""
    out = np.zeros(n_real)
    for i in prange(n_real):
        acc = m[i] * kernel_value_inv(0.0, 1.0 / h[i], kernel_id)
        for s in range(start[i], start[i + 1]):
            j = index[s]
            dx = x[i, 0] - x[j, 0]
            dy = x[i, 1] - x[j, 1]
            dz = x[i, 2] - x[j, 2]
            r = math.sqrt(dx * dx + dy * dy + dz * dz)
            hinv = 2.0 / (h[i] + h[j])
            acc += m[j] * kernel_value_inv(r * hinv, hinv, kernel_id)
        out[i] = acc
    return out


@njit(cache=True)
def viscosity_switch_rate(alpha, alpha_min, alpha_max, decay, h, c, rho, rho_dot):
    """Morris & Monaghan (1997) time-dependent α:
    α̇ = −(α − α_min)·decay·c/h + max(−∇·v, 0)(α_max − α), with ∇·v = −ρ̇/ρ.
    The AV stays where the flow is compressed and dies away in a shear or spreading flow,
    where α = 1 would act as a viscosity ν ≈ αhc/10 far above the liquid's."""
    n = alpha.shape[0]
    out = np.empty(n)
    for i in range(n):
        compression = max(rho_dot[i] / rho[i], 0.0)
        out[i] = -(alpha[i] - alpha_min) * decay * c[i] / h[i] + compression * (alpha_max - alpha[i])
    return out
