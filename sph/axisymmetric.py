"""The SPH method in r–z (`sph.geometry = "axisymmetric"`, design §4.8): the same equations
for a body of revolution, each particle a ring.

Positions are stored as (r, 0, z), so the neighbour search, the wall stop, the body and the
diagnosis are the 3D ones; the pair kernels below read columns 0 and 2 only. A particle
carries its ring mass m = ρ·2π r̃·A, with A its area in the r–z plane (state, advanced by
Ȧ = A ∇·v in the plane) and r̃ = m/(2πρA) its ring's mean radius (r̃ = r for a cell centred
on its particle; a particle on the axis has r̃ = a/2 for a cell of half-width a).

With D_I = Σ_J A_J v_IJ·∇W_IJ (the plane's compression, −∇·v) and the hoop rate
H_I = v_r/r (its limit ∂v_r/∂r on the axis):
    ρ̇_I = ρ_I (D_I − H_I)                                         continuity
    m_I v̇_I = −2π A_I Σ_J A_J (r̃_I p_I + r̃_J p_J + r̄_IJ ρ_Iρ_J Π_IJ) ∇W_IJ
              + m_I p_I/(ρ_I r_I) ê_r                               momentum
    ė_I = (p_I/ρ_I²) ρ̇_I + viscous heating                          energy
The pressure force's work is exactly Σ m (p/ρ²)ρ̇ of the off-axis particles (the pair part
against D, the hoop force against H), so the balance closes as in 3D; the pair forces are
antisymmetric, so axial momentum changes only by the wall's push. The axis is a symmetry
line: every particle within reach of it has an image at −r with v_r reversed (as the wall
has images at −z), so the supports there are complete, and a particle on the axis keeps
v_r = 0 (its images cancel its radial force exactly; it is held, as the FEM's axis nodes).
Kernels are the 3D ones normalised in 2D (`kernel_2d`).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .kernels import kernel_dwdr_2d_inv
from .pair_terms import (delta_coefficient, delta_psi_gradient, pair_artificial_viscosity, pair_riemann_dissipation,
                         ring_morris_coefficient, riemann_pressure_diffusion, viscous_denominator, wall_pair_pressure)
from .rates import WELL_POSED_MOMENT, block_max, block_sums, chunk_bounds, longest_row


# Image kinds: across the axis (r → −r), the wall (z → −z), and both.
AXIS_IMAGE, WALL_IMAGE, CORNER_IMAGE = 0, 1, 2


@njit(cache=True)
def image_sources(position, reach):
    """The real particles whose images can touch a real one, and the image kind: first the
    axis images (0 < r < reach; a particle on the axis is its own image), then the wall
    images (z < reach), then the corner images (both). Returns (source, kind, n_axis)."""
    n = position.shape[0]
    n_axis = 0
    n_wall = 0
    n_corner = 0
    for i in range(n):
        near_axis = 0.0 < position[i, 0] < reach
        near_wall = position[i, 2] < reach
        n_axis += near_axis
        n_wall += near_wall
        n_corner += near_axis and near_wall
    source = np.empty(n_axis + n_wall + n_corner, dtype=np.int64)
    kind = np.empty(n_axis + n_wall + n_corner, dtype=np.int64)
    k = 0
    for i in range(n):
        if 0.0 < position[i, 0] < reach:
            source[k] = i
            kind[k] = AXIS_IMAGE
            k += 1
    for i in range(n):
        if position[i, 2] < reach:
            source[k] = i
            kind[k] = WALL_IMAGE
            k += 1
    for i in range(n):
        if 0.0 < position[i, 0] < reach and position[i, 2] < reach:
            source[k] = i
            kind[k] = CORNER_IMAGE
            k += 1
    return source, kind, n_axis


@njit(cache=True)
def image_signs(kind):
    """The (r, z) sign of each image kind's position and velocity."""
    sr = np.empty(kind.shape[0])
    sz = np.empty(kind.shape[0])
    for k in range(kind.shape[0]):
        sr[k] = -1.0 if kind[k] != WALL_IMAGE else 1.0
        sz[k] = -1.0 if kind[k] != AXIS_IMAGE else 1.0
    return sr, sz


@njit(cache=True)
def reflected(source, kind, field, out):
    """Rows 0..N−1 of `out` are `field` (N, 3); the images' rows follow, reflected by kind."""
    n = field.shape[0]
    sr, sz = image_signs(kind)
    for i in range(n):
        out[i, 0] = field[i, 0]
        out[i, 1] = field[i, 1]
        out[i, 2] = field[i, 2]
    for k in range(source.shape[0]):
        i = source[k]
        out[n + k, 0] = sr[k] * field[i, 0]
        out[n + k, 1] = field[i, 1]
        out[n + k, 2] = sz[k] * field[i, 2]
    return out


@njit(cache=True, parallel=True)
def repeated_for_images(source, fields):
    """The rows of one (len(fields), N + G) array: each array of the tuple `fields` (per
    particle) followed by its values at the images' sources (one pass for them all)."""
    n = fields[0].shape[0]
    out = np.empty((len(fields), n + source.shape[0]))
    for i in prange(n):
        for f in range(len(fields)):
            out[f, i] = fields[f][i]
    for k in prange(source.shape[0]):
        for f in range(len(fields)):
            out[f, n + k] = fields[f][source[k]]
    return out


def with_images(source, kind, x, v, scalars):
    """Particles followed by their images: positions and velocities reflected, every array
    of `scalars` (per particle) repeated for its images."""
    n, g = x.shape[0], source.shape[0]
    xg = reflected(source, kind, x, np.empty((n + g, 3)))
    vg = reflected(source, kind, v, np.empty((n + g, 3)))
    return (xg, vg, *repeated_for_images(source, tuple(scalars)))


@njit(cache=True, inline="always")
def _pair(x, h, i, j, kernel_id):
    """(dr, dz, r², r, h̄, ∇W/|x_IJ|) of a pair in the r–z plane, the kernel normalised in 2D."""
    dx = x[i, 0] - x[j, 0]
    dz = x[i, 2] - x[j, 2]
    r2 = dx * dx + dz * dz
    r = math.sqrt(r2)
    hsum = h[i] + h[j]
    hinv = 2.0 / hsum
    dwdr = kernel_dwdr_2d_inv(r * hinv, hinv, kernel_id)
    return dx, dz, r2, r, 0.5 * hsum, dwdr / r if r > 0.0 else 0.0


@njit(cache=True, inline="always")
def _relative_velocity(v, i, j, dx, dz):
    """v_IJ in the plane (r, z) and v_IJ·x_IJ (pair_terms.relative_velocity without its y column)."""
    dvx = v[i, 0] - v[j, 0]
    dvz = v[i, 2] - v[j, 2]
    return dvx, dvz, dvx * dx + dvz * dz


@njit(cache=True, parallel=True)
def _area_over_mass(r_mass, rho, n_real):
    """2πA/m = 1/(r̃ρ) of the real particles (a pair's J is real where it receives)."""
    out = np.empty(n_real)
    for i in prange(n_real):
        out[i] = 1.0 / (r_mass[i] * rho[i])
    return out


@njit(cache=True, parallel=True)
def rz_momentum_rate(x, v, area, r_mass, rho, p, c, h, alpha, beta, n_real, n_axis_images, start, index, scheme):
    """v̇ of the module docstring, with the physical viscosity in Morris' form weighted as the
    pressure (pair_terms.ring_morris_coefficient: the plane's part of the cylindrical Laplacian,
    and its hoop part −μ v_r/(ρr²)). Images J ≥ n_real + n_axis_images are the wall's: tensile
    pressure is dropped in their pairs unless `scheme.wall_pulls`. `r_mass` is r̃. Returns
    (acceleration, wall part of a_z, max |μ_IJ| per particle)."""
    kernel_id, eta2, viscosity, n_chunks = scheme.kernel_id, scheme.eta2, scheme.viscosity, scheme.n_chunks
    riemann, riemann_eta = scheme.riemann, scheme.riemann_eta
    buf = np.zeros((n_chunks, n_real, 4))
    bounds = chunk_bounds(start, n_chunks)
    wall_from = n_real + n_axis_images
    s_of = _area_over_mass(r_mass, rho, n_real)
    width = longest_row(start)
    # One row's pair terms per block (as sph/rates.py: momentum_rate), so that the loop that
    # computes them has no branch and vectorises; the sums follow in list order.
    f_x = np.empty((n_chunks, width))
    f_z = np.empty((n_chunks, width))
    mu_abs = np.empty((n_chunks, width))
    pulls = 1.0 if scheme.wall_pulls else 0.0
    for k in prange(n_chunks):
        for i in range(bounds[k], bounds[k + 1]):
            s0 = start[i]
            row = start[i + 1] - s0
            for t in range(row):
                j = index[s0 + t]
                dx, dz, r2, r, hbar, g = _pair(x, h, i, j, kernel_id)
                dvx, dvz, vdotx = _relative_velocity(v, i, j, dx, dz)
                # A wall pair drops tension unless the wall pulls.
                keep = 1.0 if j < wall_from else pulls
                pi_ = wall_pair_pressure(p[i], keep)
                pj = wall_pair_pressure(p[j], keep)
                rbar = 0.5 * (r_mass[i] + r_mass[j])
                inv_den = viscous_denominator(r2, eta2, hbar)
                visc, mu = pair_artificial_viscosity(vdotx, hbar, inv_den, c, rho, alpha, beta, i, j)
                # The pair's force per 2π A_I A_J, and Morris' viscous coefficient.
                coef = -(r_mass[i] * pi_ + r_mass[j] * pj + rbar * rho[i] * rho[j] * visc) * g
                kv = ring_morris_coefficient(rbar, viscosity, g * r2, inv_den)
                f_x[k, t] = coef * dx + kv * dvx
                f_z[k, t] = coef * dz + kv * dvz
                mu_abs[k, t] = abs(mu) if g != 0.0 else 0.0
            if riemann:     # the Riemann solver's Π added on the same row (α = β = 0 above; a branch
                for t in range(row):    # on the form inside that loop would stop the vectoriser)
                    j = index[s0 + t]
                    dx, dz, r2, r, hbar, g = _pair(x, h, i, j, kernel_id)
                    _, _, vdotx = _relative_velocity(v, i, j, dx, dz)
                    visc, mu, _ = pair_riemann_dissipation(vdotx, r, r2, hbar, eta2, rho, c, i, j, riemann_eta)
                    coef = -0.5 * (r_mass[i] + r_mass[j]) * rho[i] * rho[j] * visc * g
                    f_x[k, t] += coef * dx
                    f_z[k, t] += coef * dz
                    mu_abs[k, t] = abs(mu) if g != 0.0 else 0.0
            ar = 0.0
            az = 0.0
            waz = 0.0
            mmax = buf[k, i, 3]
            si = s_of[i]                              # 2π A_I / m_I
            for t in range(row):
                j = index[s0 + t]
                fx = f_x[k, t]
                fz = f_z[k, t]
                abs_mu = mu_abs[k, t]
                ar += si * area[j] * fx
                az += si * area[j] * fz
                mmax = max(mmax, abs_mu)
                if j >= wall_from:
                    waz += si * area[j] * fz
                elif j < n_real:
                    sj = s_of[j]
                    buf[k, j, 0] -= sj * area[i] * fx
                    buf[k, j, 1] -= sj * area[i] * fz
                    buf[k, j, 3] = max(buf[k, j, 3], abs_mu)
            buf[k, i, 0] += ar
            buf[k, i, 1] += az
            buf[k, i, 2] += waz
            buf[k, i, 3] = mmax
    return _momentum_totals(block_sums(buf), block_max(buf, 3), x, v, rho, p, viscosity, n_real)


@njit(cache=True, parallel=True)
def _momentum_totals(totals, mu_max, x, v, rho, p, viscosity, n_real):
    """(acceleration, wall part of a_z, max |μ|) from the blocks' sums, with the hoop terms
    (rz_momentum_rate; the column of max |μ| in `totals` is summed too, and ignored)."""
    acc = np.zeros((n_real, 3))
    wall_az = np.empty(n_real)
    for i in prange(n_real):
        ri = x[i, 0]
        if ri > 0.0:                       # the hoop terms; a particle on the axis is held: a_r = 0
            acc[i, 0] = totals[i, 0] + (p[i] / (rho[i] * ri) - viscosity * v[i, 0] / (rho[i] * ri * ri))
        acc[i, 2] = totals[i, 1]
        wall_az[i] = totals[i, 2]
    return acc, wall_az, mu_max


@njit(cache=True, parallel=True)
def rz_continuity_and_heating_rates(x, v, area, r_mass, rho, p, c, h, alpha, beta, n_real, n_axis_images, start,
                                    index, scheme, grad_rho):
    """ρ̇ (with ρ̇_wall, its part from the wall's images, for the unilateral rule), the hoop
    rate H, the heating per unit mass and |∇×v| in the plane (for Balsara's limiter), in one
    pass (module docstring). The heating is each dissipative force's work, as in 3D.

    The density diffusion of the dissipation forms, as in 3D (sph/rates.py:
    continuity_and_heating_rates) with the plane's areas for volumes: with `scheme.riemann`,
    ρ_I Σ_J A_J (p_I − p_J)/Z̄ β² ∂W/∂r; with δ > 0, δ Σ_J h̄ c̄ A_J (r̄_IJ/r̃_I) ψ_IJ·∇W_IJ (the
    weight r̄/r̃_I makes the ring volumes' exchange pairwise: 2πA_I r̃_I·A_J r̄/r̃_I is symmetric),
    with `grad_rho` the plane's renormalised gradients (rz_renormalised_density_gradient).
    Returns (ρ̇, ρ̇_wall, H, heating, |∇×v|, D)."""
    kernel_id, eta2, viscosity, n_chunks = scheme.kernel_id, scheme.eta2, scheme.viscosity, scheme.n_chunks
    riemann, riemann_eta, delta = scheme.riemann, scheme.riemann_eta, scheme.delta
    # Per block: D, D from the wall, heating·m, Σ A_J v_IJ × ∇W (the plane's curl), ∂v_r/∂r,
    # and the density diffusion.
    diffusing = riemann or delta > 0.0
    buf = np.zeros((n_chunks, n_real, 6))
    diff_of = np.empty((n_chunks, longest_row(start) if diffusing else 0))     # (read only when diffusing)
    bounds = chunk_bounds(start, n_chunks)
    wall_from = n_real + n_axis_images
    s_of = _area_over_mass(r_mass, rho, n_real)
    width = longest_row(start)
    # The row's pair terms first, branch-free (as rz_momentum_rate), then the sums.
    compression_of = np.empty((n_chunks, width))
    heat_of = np.empty((n_chunks, width))
    curl_of = np.empty((n_chunks, width))
    dvr_of = np.empty((n_chunks, width))
    for k in prange(n_chunks):
        for i in range(bounds[k], bounds[k + 1]):
            s0 = start[i]
            row = start[i + 1] - s0
            for t in range(row):
                j = index[s0 + t]
                dx, dz, r2, r, hbar, g = _pair(x, h, i, j, kernel_id)
                dvx, dvz, vdotx = _relative_velocity(v, i, j, dx, dz)
                compression = vdotx * g
                rbar = 0.5 * (r_mass[i] + r_mass[j])
                inv_den = viscous_denominator(r2, eta2, hbar)
                visc, _ = pair_artificial_viscosity(vdotx, hbar, inv_den, c, rho, alpha, beta, i, j)
                kv = ring_morris_coefficient(rbar, viscosity, g * r2, inv_den)
                # Per 2π A_I A_J: half the pair's dissipative work, each side's heat.
                heat_of[k, t] = 0.5 * rbar * rho[i] * rho[j] * visc * compression - 0.5 * kv * (dvx * dvx + dvz * dvz)
                compression_of[k, t] = compression
                curl_of[k, t] = (dvz * dx - dvx * dz) * g
                dvr_of[k, t] = -dvx * dx * g         # −(v_I − v_J)_r ∂W/∂r_I: this pair's ∂v_r/∂r
            if diffusing:   # the dissipation form's own row pass (as in 3D: no branch in the loop above)
                for t in range(row):
                    j = index[s0 + t]
                    dx, dz, r2, r, hbar, g = _pair(x, h, i, j, kernel_id)
                    rbar = 0.5 * (r_mass[i] + r_mass[j])
                    if riemann:     # its Π's heat, added (α = β = 0 above), and its pressure diffusion
                        _, _, vdotx = _relative_velocity(v, i, j, dx, dz)
                        visc, _, limiter = pair_riemann_dissipation(vdotx, r, r2, hbar, eta2, rho, c, i, j,
                                                                    riemann_eta)
                        heat_of[k, t] += 0.5 * rbar * rho[i] * rho[j] * visc * (vdotx * g)
                        diff_of[k, t] = riemann_pressure_diffusion(p, rho, c, i, j, limiter) * g * r
                    else:
                        gr = grad_rho[i, 0] + grad_rho[j, 0]
                        gz = grad_rho[i, 2] + grad_rho[j, 2]
                        diff_of[k, t] = delta_coefficient(delta, hbar, c, i, j) * rbar * delta_psi_gradient(
                            rho, i, j, g, gr * dx + gz * dz)
            d_i = 0.0
            dw_i = 0.0
            q_i = 0.0
            w_i = 0.0
            dvr_i = 0.0
            si = s_of[i]
            for t in range(row):
                j = index[s0 + t]
                compression = compression_of[k, t]
                heat = heat_of[k, t]
                curl = curl_of[k, t]
                dvr_dr = dvr_of[k, t]
                d_i += area[j] * compression
                q_i += area[j] * heat * si
                w_i += area[j] * curl
                dvr_i += area[j] * dvr_dr
                if diffusing:     # Σ_J A_J T_IJ (δ: T carries r̄, divided by r̃_I below); J gets −A_I T_IJ
                    buf[k, i, 5] += area[j] * diff_of[k, t]
                    if j < n_real:
                        buf[k, j, 5] -= area[i] * diff_of[k, t]
                if j >= wall_from:
                    dw_i += area[j] * compression
                elif j < n_real:
                    buf[k, j, 0] += area[i] * compression
                    buf[k, j, 2] += area[i] * heat * s_of[j]
                    buf[k, j, 3] += area[i] * curl
                    buf[k, j, 4] += area[i] * dvr_dr
            buf[k, i, 0] += d_i
            buf[k, i, 1] += dw_i
            buf[k, i, 2] += q_i
            buf[k, i, 3] += w_i
            buf[k, i, 4] += dvr_i
    return _continuity_totals(block_sums(buf), x, v, rho, r_mass, viscosity, n_real, riemann, delta)


@njit(cache=True, parallel=True)
def _continuity_totals(totals, x, v, rho, r_mass, viscosity, n_real, riemann, delta):
    """(ρ̇, ρ̇_wall, H, heating, |∇×v|, D) from the blocks' sums (rz_continuity_and_heating_rates)."""
    rho_dot = np.empty(n_real)
    rho_dot_wall = np.empty(n_real)
    hoop = np.empty(n_real)
    heating = np.empty(n_real)
    curl_abs = np.empty(n_real)
    diffusion = np.zeros(n_real)
    for i in prange(n_real):
        d, dw, q, w, dvr = totals[i, 0], totals[i, 1], totals[i, 2], totals[i, 3], totals[i, 4]
        ri = x[i, 0]
        hoop[i] = v[i, 0] / ri if ri > 0.0 else dvr
        if ri > 0.0:
            q += viscosity * v[i, 0] * v[i, 0] / (rho[i] * ri * ri)   # the hoop viscous term's work
        rho_dot[i] = rho[i] * (d - hoop[i])
        rho_dot_wall[i] = rho[i] * dw
        heating[i] = q
        curl_abs[i] = abs(w)
        if riemann:
            diffusion[i] = rho[i] * totals[i, 5]
        elif delta > 0.0:
            diffusion[i] = totals[i, 5] / r_mass[i]
    return rho_dot, rho_dot_wall, hoop, heating, curl_abs, diffusion


@njit(cache=True, parallel=True)
def rz_renormalised_density_gradient(x, area, rho, h, n_real, start, index, kernel_id, n_chunks):
    """The plane's ⟨∇ρ⟩_I = L_I Σ_J (ρ_J − ρ_I) A_J ∇W_IJ, L_I = [Σ_J A_J ∇W_IJ ⊗ x_JI]⁻¹ (δ-SPH,
    as sph/rates.py: renormalised_density_gradient, with areas for volumes and the images
    across the axis in the sums). Returns (n_real, 3) as (∂ρ/∂r, 0, ∂ρ/∂z)."""
    buf = np.zeros((n_chunks, n_real, 5))     # M (rr, zz, rz) and b (r, z)
    bounds = chunk_bounds(start, n_chunks)
    for k in prange(n_chunks):
        for i in range(bounds[k], bounds[k + 1]):
            for s in range(start[i], start[i + 1]):
                j = index[s]
                dx, dz, r2, r, hbar, g = _pair(x, h, i, j, kernel_id)
                if g == 0.0:
                    continue
                for side in range(2):
                    a = i if side == 0 else j
                    if a >= n_real:
                        continue
                    w = (area[j] if side == 0 else area[i]) * g
                    buf[k, a, 0] -= w * dx * dx
                    buf[k, a, 1] -= w * dz * dz
                    buf[k, a, 2] -= w * dx * dz
                    buf[k, a, 3] += (rho[j] - rho[i]) * w * dx
                    buf[k, a, 4] += (rho[j] - rho[i]) * w * dz
    t = block_sums(buf)
    out = np.zeros((n_real, 3))
    for i in prange(n_real):
        a, b, c = t[i, 0], t[i, 1], t[i, 2]
        det = a * b - c * c
        if not (det > WELL_POSED_MOMENT):     # a cut support: as in 3D, the gradient is left 0
            continue
        out[i, 0] = (b * t[i, 3] - c * t[i, 4]) / det
        out[i, 2] = (a * t[i, 4] - c * t[i, 3]) / det
    return out


@njit(cache=True, parallel=True)
def area_rate(area, rho, rho_dot, hoop):
    """Ȧ = A ∇·v in the plane = −A (ρ̇/ρ + H): the area follows the density's own rate (after
    the wall's rule), so ρ·A·r̃ stays the ring's mass."""
    out = np.empty(area.shape[0])
    for i in prange(area.shape[0]):
        out[i] = -area[i] * (rho_dot[i] / rho[i] + hoop[i])
    return out


@njit(cache=True, parallel=True)
def rz_smoothing_length_rate(h, area, area_dot):
    """ḣ = (h/2) Ȧ/A: h follows the particle's extent in the plane, h ∝ A^(1/2) (the r–z
    form of design §2.3's h ∝ ρ^(−1/3))."""
    out = np.empty(h.shape[0])
    for i in prange(h.shape[0]):
        out[i] = 0.5 * h[i] * area_dot[i] / area[i]
    return out


@njit(cache=True)
def hold_axis(x, v):
    """A particle on the axis stays on it: v_r = 0 (in place)."""
    for i in range(x.shape[0]):
        if x[i, 0] == 0.0:
            v[i, 0] = 0.0
