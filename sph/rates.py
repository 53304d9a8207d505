"""The SPH rate equations (design §2, §4) as Numba kernels: the momentum rate, and the
continuity and heating rates in one pass (they share every pair quantity).

Each pair is evaluated once, from a half neighbour list (`neighbours.neighbour_list`: the
partners J > I of each real particle I, wall ghosts J ≥ n_real included). Every pair term is
symmetric or antisymmetric under I ↔ J, because pair quantities use the means h̄ = (h_I+h_J)/2,
c̄, ρ̄, ᾱ, β̄: the term for I gives the term for J by swapping m_J for m_I (and the sign of
∇W). Ghosts receive nothing. The pairs are split into `n_chunks` contiguous blocks of I of
equal pair count; a block adds its terms into its own buffer, and the buffers are summed in
block order: no two threads write one place, and the sums do not depend on thread timing.

Arrays are plain: position x (M,3), velocity v (M,3), mass m, density rho, pressure p,
sound speed c, smoothing length h, each of length M = n_real + n_ghosts.
"""
from __future__ import annotations

import math

import numba
import numpy as np
from numba import njit, prange

from .kernels import kernel_dwdr_inv, kernel_value_inv
from .pair_terms import (delta_coefficient, delta_psi_gradient, morris_coefficient, pair_artificial_viscosity,
                         pair_riemann_dissipation, relative_velocity, riemann_pressure_diffusion, viscous_denominator)


# What the continuity kernel takes for ⟨∇ρ⟩ when there is no δ-SPH (it reads none).
NO_GRADIENT = np.zeros((0, 3))


def default_chunks() -> int:
    """One block of pairs per thread the process was started with (NUMBA_NUM_THREADS), and at
    least two: the sums' order, so a record's bytes, then do not depend on how many of those
    threads it uses, or on whether it has one or two (a study's runs on a two-core host, `make
    test`'s processes, a study's grant of idle cores: impact/threads.py), and a one-thread run
    still takes the block sums path that the parallel runs take."""
    return max(2, numba.config.NUMBA_NUM_THREADS)


@njit(cache=True, parallel=True)
def pressure_terms(p, rho, squared=True):
    """p/ρ² of every particle, and with tension dropped, max(p, 0)/ρ² (for wall pairs); with
    `squared` False the paper's eq. (7) as printed, p/ρ (sph.formulation = "paper_as_printed")."""
    n = p.shape[0]
    full = np.empty(n)
    pushing = np.empty(n)
    for i in prange(n):
        inv = 1.0 / (rho[i] * rho[i]) if squared else 1.0 / rho[i]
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


@njit(cache=True)
def chunk_bounds(start, n_chunks):
    """Block boundaries over I: block k is I in [bounds[k], bounds[k+1]), holding about
    1/n_chunks of the pairs (the list's CSR offsets are its cumulative pair counts)."""
    n = start.shape[0] - 1
    bounds = np.empty(n_chunks + 1, dtype=np.int64)
    bounds[0] = 0
    total = start[n]
    i = 0
    for k in range(1, n_chunks):
        target = total * k // n_chunks
        while i < n and start[i] < target:
            i += 1
        bounds[k] = i
    bounds[n_chunks] = n
    return bounds


@njit(cache=True, parallel=True)
def block_sums(buf):
    """Σ_k buf[k] over the pair blocks, in block order (so the sums do not depend on thread
    timing): (n_blocks, n, width) → (n, width)."""
    n_blocks, n, width = buf.shape
    out = np.zeros((n, width))
    for i in prange(n):
        for c in range(width):
            total = 0.0
            for k in range(n_blocks):
                total += buf[k, i, c]
            out[i, c] = total
    return out


@njit(cache=True)
def longest_row(start):
    """The most partners any I has in the list: the length of a block's row scratch."""
    longest = 0
    for i in range(start.shape[0] - 1):
        longest = max(longest, start[i + 1] - start[i])
    return longest


@njit(cache=True, parallel=True)
def block_max(buf, column):
    """max_k buf[k, ·, column] over the pair blocks: the per-particle maximum of |μ_IJ|."""
    n_blocks, n = buf.shape[0], buf.shape[1]
    out = np.empty(n)
    for i in prange(n):
        largest = 0.0
        for k in range(n_blocks):
            largest = max(largest, buf[k, i, column])
        out[i] = largest
    return out


@njit(cache=True, parallel=True)
def momentum_rate(x, v, m, rho, p, c, h, alpha, beta, n_real, start, index, scheme):
    """v̇_I = −Σ_J m_J (p_I/ρ_I² + p_J/ρ_J² + Π_IJ) ∇_I W_IJ + viscous term (design §2.2).

    Π_IJ is Monaghan's artificial viscosity, or with `scheme.riemann` the limited Riemann solver's
    dissipation (sph/pair_terms.py, design §4.9). With `scheme.volume_form` (the Riemann solver and
    δ-SPH) the pressure term is theirs, (p_I + p_J)/(ρ_Iρ_J) (Zhang, Hu & Adams 2017's 2p̄/(ρ_Iρ_J);
    Marrone et al. 2011), the partner of their continuity equation's ρ_I Σ_J V_J form
    (continuity_and_heating_rates). The physical viscosity is Morris' (pair_terms.morris_coefficient).
    In pairs with a wall ghost, tensile pressure is dropped (the wall only pushes), unless
    `scheme.wall_pulls` (impact.wall = "bilateral").
    `alpha`, `beta` are per-particle viscosity coefficients; a pair uses their means.
    Returns (acceleration, wall part of a_z, max |μ_IJ| per particle for the time step).
    """
    kernel_id, eta2, viscosity, wall_pulls = scheme.kernel_id, scheme.eta2, scheme.viscosity, scheme.wall_pulls
    n_chunks = scheme.n_chunks
    # Per block: a_x, a_y, a_z, wall a_z, max|μ|. (Indexed buf[k, i, ·], never through a
    # view buf[k]: a view is an alias, and with none Numba tells LLVM that no two arrays of
    # the block's loop overlap, which is what lets it vectorise the row loop below.)
    buf = np.zeros((n_chunks, n_real, 5))
    p_term, p_term_wall = pressure_terms(p, rho, scheme.squared)
    bounds = chunk_bounds(start, n_chunks)
    width = longest_row(start)
    # One row's pair terms per block: the force per unit partner mass f and |μ|.
    f_x = np.empty((n_chunks, width))
    f_y = np.empty((n_chunks, width))
    f_z = np.empty((n_chunks, width))
    mu_abs = np.empty((n_chunks, width))
    inside = np.empty((n_chunks, width))   # 1.0 or 0.0 (a bool array stops the vectoriser)
    viscous = viscosity > 0.0
    volume_form = scheme.volume_form
    riemann_weight = 1.0 if scheme.riemann else 0.0
    riemann_eta = scheme.riemann_eta
    tension_dropped = not wall_pulls    # in wall pairs (the wall only pushes)
    for k in prange(n_chunks):
        for i in range(bounds[k], bounds[k + 1]):
            s0 = start[i]
            row = start[i + 1] - s0
            # 1. The row's pair terms. No branch and no write outside the row scratch, so
            # LLVM vectorises this loop (the partners' fields are gathered).
            # (The Riemann solver's Π comes in a row pass of its own below: a branch on the
            # dissipation form inside this loop would stop the vectoriser.)
            for t in range(row):
                j = index[s0 + t]
                dx, dy, dz, r2, r, hbar, dwdr = pair_geometry(x, h, i, j, kernel_id)
                grad = dwdr / r                      # ∇_I W = grad·(x_I − x_J) = −∇_J W
                dvx, dvy, dvz, vdotx = relative_velocity(v, i, j, dx, dy, dz)
                pushing = p_term_wall[i] + p_term_wall[j]
                full = p_term[i] + p_term[j]
                term = pushing if j >= n_real and not wall_pulls else full
                inv_den = viscous_denominator(r2, eta2, hbar)
                visc, mu = pair_artificial_viscosity(vdotx, hbar, inv_den, c, rho, alpha, beta, i, j)
                coef = -(term + visc) * grad
                kv = morris_coefficient(viscosity, rho, i, j, dwdr * r, inv_den)
                f_x[k, t] = coef * dx + kv * dvx if viscous else coef * dx
                f_y[k, t] = coef * dy + kv * dvy if viscous else coef * dy
                f_z[k, t] = coef * dz + kv * dvz if viscous else coef * dz
                mu_abs[k, t] = abs(mu)
                # In the support, and not a coincident pair:
                inside[k, t] = 1.0 if (dwdr != 0.0) & (r != 0.0) else 0.0
            if volume_form:     # the pressure term (p_I + p_J)/(ρ_Iρ_J) in the place of p_I/ρ_I² + p_J/ρ_J²,
                for t in range(row):    # and the Riemann solver's Π added (α = β = 0 above)
                    j = index[s0 + t]
                    dx, dy, dz, r2, r, hbar, dwdr = pair_geometry(x, h, i, j, kernel_id)
                    # (Names of its own: a name shared with the loop above, assigned here under a
                    # condition, can stop the vectoriser there.)
                    _, _, _, vdotx_volume = relative_velocity(v, i, j, dx, dy, dz)
                    pi_riemann, mu_riemann, _ = pair_riemann_dissipation(vdotx_volume, r, r2, hbar, eta2, rho, c,
                                                                         i, j, riemann_eta)
                    # (`&`, not `and`: a short-circuit is a branch, which stops the vectoriser)
                    wall_pair = (j >= n_real) & tension_dropped
                    p_sum = max(p[i], 0.0) + max(p[j], 0.0) if wall_pair else p[i] + p[j]
                    standard = p_term_wall[i] + p_term_wall[j] if wall_pair else p_term[i] + p_term[j]
                    # (δ-SPH: its artificial viscosity is above, so the Riemann Π is weighted 0)
                    coef_volume = -(riemann_weight * pi_riemann + p_sum / (rho[i] * rho[j]) - standard) * (dwdr / r)
                    f_x[k, t] += coef_volume * dx
                    f_y[k, t] += coef_volume * dy
                    f_z[k, t] += coef_volume * dz
                    mu_abs[k, t] = abs(mu_riemann)
            # 2. The sums, in list order: a_I += m_J f, a_J −= m_I f.
            ax = 0.0
            ay = 0.0
            az = 0.0
            waz = 0.0
            mmax = buf[k, i, 4]
            for t in range(row):
                if inside[k, t] == 0.0:
                    continue
                j = index[s0 + t]
                fx = f_x[k, t]
                fy = f_y[k, t]
                fz = f_z[k, t]
                abs_mu = mu_abs[k, t]
                mmax = max(mmax, abs_mu)
                ax += m[j] * fx
                ay += m[j] * fy
                az += m[j] * fz
                if j >= n_real:
                    waz += m[j] * fz
                else:
                    buf[k, j, 0] -= m[i] * fx
                    buf[k, j, 1] -= m[i] * fy
                    buf[k, j, 2] -= m[i] * fz
                    buf[k, j, 4] = max(buf[k, j, 4], abs_mu)
            buf[k, i, 0] += ax
            buf[k, i, 1] += ay
            buf[k, i, 2] += az
            buf[k, i, 3] += waz
            buf[k, i, 4] = mmax
    totals = block_sums(buf)             # (the column of max |μ| is summed too, and ignored)
    return totals[:, 0:3].copy(), totals[:, 3].copy(), block_max(buf, 4)


@njit(cache=True, parallel=True)
def continuity_and_heating_rates(x, v, m, rho, p, c, h, alpha, beta, n_real, start, index, scheme, grad_rho):
    """Two rates in one pass over the pairs (they share every pair quantity):

    continuity (paper eq. 10): ρ̇_I = Σ_J m_J (v_I − v_J)·∇_I W_IJ, or with a form that diffuses
    (the Riemann solver, δ-SPH) their ρ̇_I = ρ_I Σ_J V_J (v_I − v_J)·∇_I W_IJ (Zhang, Hu & Adams
    2017; Marrone et al. 2011; V = m/ρ, so ρ̇/ρ is the support's −∇·v and no step takes ρ below
    0 while Δt|∇·v| < 1, as the r–z kernel has it), returned with ρ̇_wall, its part from wall
    ghosts, which the wall's unilateral rule needs apart;
    heating (design §4): q_I = ½ Σ_J m_J Π_IJ v_IJ·∇_I W_IJ − ½ Σ_J K_IJ |v_IJ|², K_IJ the
    (negative) Morris coefficient of the momentum equation, so each dissipative force's work
    reappears as heat.

    The reversible part of the energy equation, ½ Σ_J m_J (p_I/ρ_I² + p_J/ρ_J²) v_IJ·∇_I W_IJ
    (with a form that diffuses, ½ Σ_J m_J (p_I + p_J)/(ρ_Iρ_J) v_IJ·∇_I W_IJ, momentum_rate's
    partner with its `volume_form`),
    sums over all particles to the same total as (p_I/ρ_I²)·ρ̇_I; the solver uses the
    latter, particle by particle, in the closed-form energy update (`integrate.energy_update`).

    With `scheme.want_curl`, also |∇×v_I| = |(1/ρ_I) Σ_J m_J v_JI × ∇_I W_IJ| (Monaghan 1992), for
    Balsara's limiter; otherwise that array is zero.

    The density diffusion D of the dissipation forms (design §4.9), apart from ρ̇ (the energy's
    work term takes ρ̇ only):
    - `scheme.riemann`: the Riemann solver's interface velocity in the continuity equation,
      D_I = ρ_I Σ_J V_J (p_I − p_J)/Z̄ β² ∂W/∂r (pair_terms.riemann_pressure_diffusion), V = m/ρ;
      zero for separating pairs;
    - `scheme.delta` > 0 (δ-SPH, Antuono et al. 2010): D_I = δ Σ_J h̄ c̄ V_J ψ_IJ·∇_I W_IJ
      (pair_terms.delta_psi_gradient), `grad_rho` the renormalised gradients
      (renormalised_density_gradient; images included; any (·, 3) array when δ = 0).
    Returns (ρ̇, ρ̇_wall, heating, |∇×v|, D).
    """
    kernel_id, eta2, viscosity, want_curl = scheme.kernel_id, scheme.eta2, scheme.viscosity, scheme.want_curl
    n_chunks, riemann, riemann_eta, delta = scheme.n_chunks, scheme.riemann, scheme.riemann_eta, scheme.delta
    # Per block: ρ̇, ρ̇ from the wall, heating, and Σ m_J v_IJ × x_IJ·grad (curl, 3).
    # v_IJ·∇_I W_IJ = v_JI·∇_J W_JI and v_IJ × ∇_I W_IJ = v_JI × ∇_J W_JI, so each term of J
    # is that of I with m_I in place of m_J. (buf is indexed, never viewed: see momentum_rate.)
    buf = np.zeros((n_chunks, n_real, 6 if want_curl else 3))
    diffusing = riemann or delta > 0.0
    diff_buf = np.zeros((n_chunks, n_real, 1 if diffusing else 0))
    # The continuity sums' weight of a partner: its mass, or with a form that diffuses its
    # volume (ρ̇ is multiplied by ρ_I after the sums).
    weight = m / rho if diffusing else m
    bounds = chunk_bounds(start, n_chunks)
    width = longest_row(start)
    diff_of = np.empty((n_chunks, width if diffusing else 0))     # (read only when diffusing)
    compression_of = np.empty((n_chunks, width))
    heat_of = np.empty((n_chunks, width))
    w_x = np.empty((n_chunks, width))
    w_y = np.empty((n_chunks, width))
    w_z = np.empty((n_chunks, width))
    inside = np.empty((n_chunks, width))   # 1.0 or 0.0 (a bool array stops the vectoriser)
    viscous = viscosity > 0.0
    for k in prange(n_chunks):
        for i in range(bounds[k], bounds[k + 1]):
            s0 = start[i]
            row = start[i + 1] - s0
            # 1. The row's pair terms, vectorised (see momentum_rate).
            # The dissipation form picks the loop (a branch inside it would stop the vectoriser):
            # Π_IJ is Monaghan's, or with `riemann` the Riemann solver's (a second row pass).
            for t in range(row):
                j = index[s0 + t]
                dx, dy, dz, r2, r, hbar, dwdr = pair_geometry(x, h, i, j, kernel_id)
                dvx, dvy, dvz, vdotx = relative_velocity(v, i, j, dx, dy, dz)
                g = dwdr / r
                compression = vdotx * g
                inv_den = viscous_denominator(r2, eta2, hbar)
                visc, _ = pair_artificial_viscosity(vdotx, hbar, inv_den, c, rho, alpha, beta, i, j)
                heat = 0.5 * visc * compression
                kv = morris_coefficient(viscosity, rho, i, j, dwdr * r, inv_den)
                compression_of[k, t] = compression
                heat_of[k, t] = heat - 0.5 * kv * (dvx * dvx + dvy * dvy + dvz * dvz) if viscous else heat
                if want_curl:   # (loop-invariant: the loop stays vectorised, `python -m sph.simd`)
                    w_x[k, t] = (dvy * dz - dvz * dy) * g
                    w_y[k, t] = (dvz * dx - dvx * dz) * g
                    w_z[k, t] = (dvx * dy - dvy * dx) * g
                inside[k, t] = 1.0 if (dwdr != 0.0) & (r != 0.0) else 0.0
            if diffusing:   # the dissipation form's own row pass (a branch in the loop above would stop
                for t in range(row):    # the vectoriser)
                    j = index[s0 + t]
                    dx, dy, dz, r2, r, hbar, dwdr = pair_geometry(x, h, i, j, kernel_id)
                    if riemann:     # its Π's heat, added (α = β = 0 above), and its pressure diffusion
                        _, _, _, vdotx = relative_velocity(v, i, j, dx, dy, dz)
                        visc, _, limiter = pair_riemann_dissipation(vdotx, r, r2, hbar, eta2, rho, c, i, j,
                                                                    riemann_eta)
                        heat_of[k, t] += 0.5 * visc * (vdotx * (dwdr / r))
                        diff_of[k, t] = riemann_pressure_diffusion(p, rho, c, i, j, limiter) * dwdr
                    else:           # δ-SPH: δ h̄ c̄ ψ_IJ·∇_I W_IJ
                        g = dwdr / r
                        gx = grad_rho[i, 0] + grad_rho[j, 0]
                        gy = grad_rho[i, 1] + grad_rho[j, 1]
                        gz = grad_rho[i, 2] + grad_rho[j, 2]
                        diff_of[k, t] = delta_coefficient(delta, hbar, c, i, j) * delta_psi_gradient(
                            rho, i, j, g, gx * dx + gy * dy + gz * dz)
            # 2. The sums, in list order.
            drho_i = 0.0
            drho_wall = 0.0
            heat_i = 0.0
            for t in range(row):
                if inside[k, t] == 0.0:
                    continue
                j = index[s0 + t]
                compression = compression_of[k, t]
                heat = heat_of[k, t]
                drho_i += weight[j] * compression
                heat_i += m[j] * heat
                if diffusing:    # Σ_J V_J T_IJ; J gets −V_I T_IJ (T_JI = −T_IJ)
                    diff_buf[k, i, 0] += weight[j] * diff_of[k, t]
                    if j < n_real:
                        diff_buf[k, j, 0] -= weight[i] * diff_of[k, t]
                if j >= n_real:
                    drho_wall += weight[j] * compression
                else:
                    buf[k, j, 0] += weight[i] * compression
                    buf[k, j, 2] += m[i] * heat
                if want_curl:
                    wx = w_x[k, t]
                    wy = w_y[k, t]
                    wz = w_z[k, t]
                    buf[k, i, 3] += m[j] * wx
                    buf[k, i, 4] += m[j] * wy
                    buf[k, i, 5] += m[j] * wz
                    if j < n_real:
                        buf[k, j, 3] += m[i] * wx
                        buf[k, j, 4] += m[i] * wy
                        buf[k, j, 5] += m[i] * wz
            buf[k, i, 0] += drho_i
            buf[k, i, 1] += drho_wall
            buf[k, i, 2] += heat_i
    return _continuity_totals(block_sums(buf), block_sums(diff_buf), rho, n_real, want_curl, riemann, diffusing)


@njit(cache=True, parallel=True)
def _continuity_totals(totals, diff_totals, rho, n_real, want_curl, riemann, diffusing):
    """(ρ̇, ρ̇_wall, heating, |∇×v|, D) from the blocks' sums (continuity_and_heating_rates)."""
    curl = np.zeros(n_real)
    if want_curl:
        for i in prange(n_real):
            curl[i] = math.sqrt(totals[i, 3] ** 2 + totals[i, 4] ** 2 + totals[i, 5] ** 2) / rho[i]
    rho_dot, rho_dot_wall, heating = totals[:, 0].copy(), totals[:, 1].copy(), totals[:, 2].copy()
    if diffusing:
        for i in prange(n_real):
            rho_dot[i] *= rho[i]
            rho_dot_wall[i] *= rho[i]
    diffusion = np.zeros(n_real)
    if diffusing:
        for i in prange(n_real):
            diffusion[i] = diff_totals[i, 0] * rho[i] if riemann else diff_totals[i, 0]
    return rho_dot, rho_dot_wall, heating, curl, diffusion


# A full support gives Σ_J V_J ∇W ⊗ x_JI ≈ I (det ≈ 1); a support cut by a free surface or a
# cavity, det < 1. Below this the inverse amplifies the sums' noise more than it corrects:
# the gradient is left 0 there, and the δ term is Molteni's plain diffusion (design §4.9).
WELL_POSED_MOMENT = 0.3


@njit(cache=True, parallel=True)
def renormalised_density_gradient(x, m, rho, h, n_real, start, index, kernel_id, n_chunks):
    """⟨∇ρ⟩_I = L_I Σ_J (ρ_J − ρ_I) V_J ∇_I W_IJ with L_I = [Σ_J V_J ∇_I W_IJ ⊗ x_JI]⁻¹ (the
    renormalised gradient of δ-SPH, Antuono et al. 2010; design §4.9): exact for a linear
    field wherever L is well posed; 0 where det(L⁻¹) ≤ WELL_POSED_MOMENT (a support cut by a
    surface or a cavity). In 3D; the r–z form is sph/axisymmetric.py's."""
    buf = np.zeros((n_chunks, n_real, 9))     # M (xx, yy, zz, xy, xz, yz) and b (x, y, z)
    bounds = chunk_bounds(start, n_chunks)
    for k in prange(n_chunks):
        for i in range(bounds[k], bounds[k + 1]):
            for s in range(start[i], start[i + 1]):
                j = index[s]
                dx, dy, dz, r2, r, hbar, dwdr = pair_geometry(x, h, i, j, kernel_id)
                if dwdr == 0.0 or r == 0.0:
                    continue
                g = dwdr / r
                # Both particles get −V·g x_IJ ⊗ x_IJ in M and (ρ_J − ρ_I)V·g x_IJ in b.
                for side in range(2):
                    a = i if side == 0 else j
                    if a >= n_real:
                        continue
                    w = (m[j] / rho[j] if side == 0 else m[i] / rho[i]) * g
                    buf[k, a, 0] -= w * dx * dx
                    buf[k, a, 1] -= w * dy * dy
                    buf[k, a, 2] -= w * dz * dz
                    buf[k, a, 3] -= w * dx * dy
                    buf[k, a, 4] -= w * dx * dz
                    buf[k, a, 5] -= w * dy * dz
                    buf[k, a, 6] += (rho[j] - rho[i]) * w * dx
                    buf[k, a, 7] += (rho[j] - rho[i]) * w * dy
                    buf[k, a, 8] += (rho[j] - rho[i]) * w * dz
    t = block_sums(buf)
    out = np.zeros((n_real, 3))
    for i in prange(n_real):
        a, b, c, d, e, f = t[i, 0], t[i, 1], t[i, 2], t[i, 3], t[i, 4], t[i, 5]
        # M = [[a, d, e], [d, b, f], [e, f, c]] (symmetric): its inverse by cofactors.
        c00 = b * c - f * f
        c01 = e * f - d * c
        c02 = d * f - b * e
        det = a * c00 + d * c01 + e * c02
        if not (det > WELL_POSED_MOMENT):
            continue
        c11 = a * c - e * e
        c12 = d * e - a * f
        c22 = a * b - d * d
        bx, by, bz = t[i, 6], t[i, 7], t[i, 8]
        out[i, 0] = (c00 * bx + c01 * by + c02 * bz) / det
        out[i, 1] = (c01 * bx + c11 * by + c12 * bz) / det
        out[i, 2] = (c02 * bx + c12 * by + c22 * bz) / det
    return out


@njit(cache=True, parallel=True)
def summation_density(x, m, h, n_real, start, index, kernel_id, n_chunks):
    """ρ_I = Σ_J m_J W_IJ including I itself (paper eq. 4), the optional density."""
    buf = np.zeros((n_chunks, n_real))
    bounds = chunk_bounds(start, n_chunks)
    for k in prange(n_chunks):
        b = buf[k]
        for i in range(bounds[k], bounds[k + 1]):
            acc = m[i] * kernel_value_inv(0.0, 1.0 / h[i], kernel_id)
            for s in range(start[i], start[i + 1]):
                j = index[s]
                dx = x[i, 0] - x[j, 0]
                dy = x[i, 1] - x[j, 1]
                dz = x[i, 2] - x[j, 2]
                r = math.sqrt(dx * dx + dy * dy + dz * dz)
                hinv = 2.0 / (h[i] + h[j])
                w = kernel_value_inv(r * hinv, hinv, kernel_id)
                acc += m[j] * w
                if j < n_real:
                    b[j] += m[i] * w
            b[i] += acc
    return block_sums(buf.reshape(n_chunks, n_real, 1))[:, 0].copy()
