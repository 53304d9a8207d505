"""ALE mode of the FEM reference (design §5): rezone the r–z mesh, then remap conservatively.

The mesh is the scikit-fem tensor mesh of `mesh.build_mesh`, so it stays logically
rectangular: node (i, j) is i·(nz+1) + j and element (i, j) is i·nz + j, i along r, j along z.

Rezone (smoothing.py `smooth_mesh`): Winslow's equipotential smoothing, with the quality
measure it is judged by; rezone.py decides when.

Remap (`remap`): a swept-face flux remap (Margolin & Shashkov 2003; Benson 1992, §5), second
order with a monotone limiter, in r-weighted (2πr) volumes:
- element mass, with a limited linear density reconstruction;
- internal energy, as mass flux × limited linear specific energy;
- momentum, as element momenta (each element's corner masses times its nodes' velocities),
  remapped as mass flux × limited linear velocity; each node then receives the change of
  its elements' gathered masses and momenta (`remap`).
Every interior face's flux leaves one element and enters the other, so mass and momentum are
conserved to round-off; constant fields and linear density or specific energy are remapped
exactly, and a uniform velocity stays uniform. The kinetic energy the momentum remap loses is put back as internal energy, in
proportion to mass; a gain (which cannot be taken back from a cold element) is recorded as
the remap's energy.

Erosion (rezone.py `erode`): an element that the rezone cannot keep thick enough leaves the
body. Its nodes are then held fixed by the rezone (`smooth_mesh(fixed=...)`), so none of its
faces sweeps anything and the remap never moves mass into or out of it; its neighbours
remap at first order, and only the live elements' quality counts.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

TWO_PI = 2.0 * math.pi


@njit(cache=True, inline="always")
def _polygon_moments(r, z):
    """2π∫r dA, 2π∫r·r dA, 2π∫r·z dA of a polygon (vertices in order; signed): its Pappus
    volume and first moments, by Green's theorem, so any decomposition adds up exactly."""
    n = len(r)
    v = 0.0
    mr = 0.0
    mz = 0.0
    for i in range(n):
        j = (i + 1) % n
        cross = r[i] * z[j] - r[j] * z[i]
        v += (r[i] + r[j]) * cross
        mr += (r[i] * r[i] + r[i] * r[j] + r[j] * r[j]) * cross
        mz += (r[i] * z[j] + 2.0 * r[i] * z[i] + 2.0 * r[j] * z[j] + r[j] * z[i]) * cross
    return TWO_PI * v / 6.0, TWO_PI * mr / 12.0, TWO_PI * mz / 24.0


@njit(cache=True)
def element_moments(x, nr, nz):
    """Per element (i, j): volume and r-weighted centroid (E,), (E, 2), CCW corners
    (i,j), (i+1,j), (i+1,j+1), (i,j+1)."""
    n_el = nr * nz
    vol = np.empty(n_el)
    cen = np.empty((n_el, 2))
    for i in range(nr):
        for j in range(nz):
            a, b, c, d = i * (nz + 1) + j, (i + 1) * (nz + 1) + j, (i + 1) * (nz + 1) + j + 1, i * (nz + 1) + j + 1
            v, mr, mz = _polygon_moments((x[a, 0], x[b, 0], x[c, 0], x[d, 0]), (x[a, 1], x[b, 1], x[c, 1], x[d, 1]))
            e = i * nz + j
            vol[e] = v
            if v != 0.0:
                cen[e, 0] = mr / v
                cen[e, 1] = mz / v
            else:   # a flattened (eroded) element: the mean of its corners
                cen[e, 0] = 0.25 * (x[a, 0] + x[b, 0] + x[c, 0] + x[d, 0])
                cen[e, 1] = 0.25 * (x[a, 1] + x[b, 1] + x[c, 1] + x[d, 1])
    return vol, cen


@njit(cache=True)
def corner_volumes(x, nr, nz):
    """∫_e N_a 2πr dA per element and corner (E, 4), corners in (i,j), (i+1,j), (i+1,j+1),
    (i,j+1) order: 2×2 Gauss is exact for N_a·r·|J| (bilinear × bilinear × linear)."""
    g = 1.0 / math.sqrt(3.0)
    out = np.zeros((nr * nz, 4))
    xi_c = (-1.0, 1.0, 1.0, -1.0)
    eta_c = (-1.0, -1.0, 1.0, 1.0)
    for i in range(nr):
        for j in range(nz):
            nodes = (i * (nz + 1) + j, (i + 1) * (nz + 1) + j, (i + 1) * (nz + 1) + j + 1, i * (nz + 1) + j + 1)
            e = i * nz + j
            for gp in range(4):
                xi = g * xi_c[gp]
                eta = g * eta_c[gp]
                r = 0.0
                dr_dxi = 0.0
                dr_deta = 0.0
                dz_dxi = 0.0
                dz_deta = 0.0
                for a in range(4):
                    n_a = 0.25 * (1 + xi_c[a] * xi) * (1 + eta_c[a] * eta)
                    r += n_a * x[nodes[a], 0]
                    dr_dxi += 0.25 * xi_c[a] * (1 + eta_c[a] * eta) * x[nodes[a], 0]
                    dr_deta += 0.25 * eta_c[a] * (1 + xi_c[a] * xi) * x[nodes[a], 0]
                    dz_dxi += 0.25 * xi_c[a] * (1 + eta_c[a] * eta) * x[nodes[a], 1]
                    dz_deta += 0.25 * eta_c[a] * (1 + xi_c[a] * xi) * x[nodes[a], 1]
                jac = dr_dxi * dz_deta - dr_deta * dz_dxi
                for a in range(4):
                    n_a = 0.25 * (1 + xi_c[a] * xi) * (1 + eta_c[a] * eta)
                    out[e, a] += TWO_PI * n_a * r * jac
    return out


@njit(cache=True)
def _least_squares_gradients(q, cen, nr, nz):
    """Gradient of an element field from its face neighbours (least squares on the
    r-weighted centroids): exact for a linear field."""
    g = np.zeros((nr * nz, 2))
    for i in range(nr):
        for j in range(nz):
            e = i * nz + j
            a11 = 0.0
            a12 = 0.0
            a22 = 0.0
            b1 = 0.0
            b2 = 0.0
            for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                ii, jj = i + di, j + dj
                if 0 <= ii < nr and 0 <= jj < nz:
                    f = ii * nz + jj
                    dr = cen[f, 0] - cen[e, 0]
                    dz = cen[f, 1] - cen[e, 1]
                    dq = q[f] - q[e]
                    a11 += dr * dr
                    a12 += dr * dz
                    a22 += dz * dz
                    b1 += dr * dq
                    b2 += dz * dq
            det = a11 * a22 - a12 * a12
            if det > 1e-30 * (a11 + a22) ** 2:
                g[e, 0] = (a22 * b1 - a12 * b2) / det
                g[e, 1] = (a11 * b2 - a12 * b1) / det
    return g


@njit(cache=True)
def limited_gradients(q, cen, nr, nz):
    """Least-squares gradients limited (Barth–Jespersen) so that the reconstruction halfway to
    each face neighbour's centroid — near where the swept regions sit — stays within the 3×3
    neighbourhood of means: no new extrema there, and a linear field (whose value halfway is
    the mean of the two means) is left alone."""
    g = _least_squares_gradients(q, cen, nr, nz)
    for i in range(nr):
        for j in range(nz):
            e = i * nz + j
            lo = q[e]
            hi = q[e]
            for ii in range(max(i - 1, 0), min(i + 2, nr)):
                for jj in range(max(j - 1, 0), min(j + 2, nz)):
                    lo = min(lo, q[ii * nz + jj])
                    hi = max(hi, q[ii * nz + jj])
            phi = 1.0
            for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                ii, jj = i + di, j + dj
                if not (0 <= ii < nr and 0 <= jj < nz):
                    continue
                f = ii * nz + jj
                d = 0.5 * (g[e, 0] * (cen[f, 0] - cen[e, 0]) + g[e, 1] * (cen[f, 1] - cen[e, 1]))
                span = abs(hi - lo) + abs(q[e])
                if d > 1e-14 * span:
                    phi = min(phi, (hi - q[e]) / d)
                elif d < -1e-14 * span:
                    phi = min(phi, (lo - q[e]) / d)
            g[e, 0] *= phi
            g[e, 1] *= phi
    return g


@njit(cache=True)
def _swept(x_old, x_new, p, q):
    """Volume and first moments of the region face p→q sweeps, signed so that it is what the
    element on the face's left (the face runs counter-clockwise around it) gains."""
    return _polygon_moments((x_old[p, 0], x_new[p, 0], x_new[q, 0], x_old[q, 0]),
                            (x_old[p, 1], x_new[p, 1], x_new[q, 1], x_old[q, 1]))


@njit(cache=True)
def interior_faces(nr, nz):
    """(F, 4) rows (left, right, p, q) of the interior faces, element by element: the radial
    face of (i, j) to (i+1, j), nodes (i+1, j) → (i+1, j+1), then its axial face to (i, j+1),
    nodes (i+1, j+1) → (i, j+1); p → q runs counter-clockwise around `left`."""
    out = np.empty(((nr - 1) * nz + nr * (nz - 1), 4), dtype=np.int64)
    k = 0
    for i in range(nr):
        for j in range(nz):
            left = i * nz + j
            if i + 1 < nr:
                out[k, 0], out[k, 1] = left, (i + 1) * nz + j
                out[k, 2], out[k, 3] = (i + 1) * (nz + 1) + j, (i + 1) * (nz + 1) + j + 1
                k += 1
            if j + 1 < nz:
                out[k, 0], out[k, 1] = left, i * nz + j + 1
                out[k, 2], out[k, 3] = (i + 1) * (nz + 1) + j + 1, i * (nz + 1) + j + 1
                k += 1
    return out


@njit(cache=True)
def _flux_pass(x_old, x_new, nr, nz, cen, rho, spec_e, vel_r, vel_z, g_rho, g_e, g_vr, g_vz, mass, energy,
               momentum):
    """One remap pass: every interior face's fluxes applied to its two elements."""
    m_new = mass.copy()
    u_new = energy.copy()
    p_new = momentum.copy()
    faces = interior_faces(nr, nz)
    for f in range(faces.shape[0]):
        left, right, p, q = faces[f, 0], faces[f, 1], faces[f, 2], faces[f, 3]
        if (x_old[p, 0] == x_new[p, 0] and x_old[p, 1] == x_new[p, 1] and x_old[q, 0] == x_new[q, 0]
                and x_old[q, 1] == x_new[q, 1]):
            continue                        # a face that did not move sweeps nothing
        dv, mr, mz = _swept(x_old, x_new, p, q)
        u = right if dv > 0.0 else left     # the swept region lies in the element it leaves
        # ∫ over the swept region of a linear field about u's centroid: value·dV + g·(M1 − dV·x̄).
        off_r = mr - dv * cen[u, 0]
        off_z = mz - dv * cen[u, 1]
        fm = rho[u] * dv + g_rho[u, 0] * off_r + g_rho[u, 1] * off_z
        fe = spec_e[u] * fm + rho[u] * (g_e[u, 0] * off_r + g_e[u, 1] * off_z)
        fpr = vel_r[u] * fm + rho[u] * (g_vr[u, 0] * off_r + g_vr[u, 1] * off_z)
        fpz = vel_z[u] * fm + rho[u] * (g_vz[u, 0] * off_r + g_vz[u, 1] * off_z)
        m_new[left] += fm
        m_new[right] -= fm
        u_new[left] += fe
        u_new[right] -= fe
        p_new[left, 0] += fpr
        p_new[right, 0] -= fpr
        p_new[left, 1] += fpz
        p_new[right, 1] -= fpz
    return m_new, u_new, p_new


def _near_eroded(alive, nr, nz):
    """Elements with an eroded element (or themselves eroded) in their 3×3 neighbourhood: the
    ones whose gradient or limiter would read an eroded element's meaningless fields."""
    dead = ~alive.reshape(nr, nz)
    near = dead.copy()
    near[1:, :] |= dead[:-1, :]
    near[:-1, :] |= dead[1:, :]
    grown = near.copy()
    grown[:, 1:] |= near[:, :-1]
    grown[:, :-1] |= near[:, 1:]
    return grown.ravel()


def remap_element_fields(x_old, x_new, nr, nz, mass, energy, momentum, alive=None):
    """Swept-face remap of element mass, internal energy and momentum (E,), (E,), (E, 2)
    from the old mesh to the new one; returns the new three arrays (module docstring).
    Eroded elements (not `alive`) have fixed nodes, so no flux touches them; their
    neighbours remap at first order, for their stencils would read eroded fields.

    Positivity: an element whose outflow, taken from its own limited reconstruction, would
    leave it with less than a tenth of its mass or with negative internal energy (a nearly
    empty, cavitated element next to dense ones) has its gradients zeroed and the pass is
    repeated; first-order upwind fluxes keep every mass positive on a valid new mesh."""
    vol, cen = element_moments(x_old, nr, nz)
    if alive is not None:
        vol = np.where(alive, vol, 1.0)   # an eroded element may have folded (volume ≤ 0)
    rho = mass / vol
    spec_e = energy / mass
    vel_r = momentum[:, 0] / mass
    vel_z = momentum[:, 1] / mass
    grads = [limited_gradients(q, cen, nr, nz) for q in (rho, spec_e, vel_r, vel_z)]
    if alive is not None and not alive.all():
        near = _near_eroded(alive, nr, nz)
        for g in grads:
            g[near] = 0.0
    for _ in range(4):
        m_new, u_new, p_new = _flux_pass(x_old, x_new, nr, nz, cen, rho, spec_e, vel_r, vel_z, *grads,
                                         mass, energy, momentum)
        bad = (m_new < 0.1 * mass) | ((u_new < 0.0) & (energy >= 0.0))
        if not bad.any():
            break
        for g in grads:
            g[bad] = 0.0
    return m_new, u_new, p_new


@njit(cache=True)
def element_momenta(v, corner_mass, order):
    """P_e = Σ_a cm_ea v_a: the momentum of each element's share of its nodes' mass."""
    out = np.zeros((order.shape[0], 2))
    for e in range(order.shape[0]):
        for a in range(4):
            n = order[e, a]
            out[e, 0] += corner_mass[e, a] * v[n, 0]
            out[e, 1] += corner_mass[e, a] * v[n, 1]
    return out


@njit(cache=True)
def gather(p_el, m_el, corner_mass, order, n_nodes):
    """Σ_e cm_ea and Σ_e (cm_ea/m_e) P_e per node: element masses and momenta back on nodes."""
    mass = np.zeros(n_nodes)
    mom = np.zeros((n_nodes, 2))
    for e in range(order.shape[0]):
        for a in range(4):
            n = order[e, a]
            mass[n] += corner_mass[e, a]
            w = corner_mass[e, a] / m_el[e]
            mom[n, 0] += w * p_el[e, 0]
            mom[n, 1] += w * p_el[e, 1]
    return mass, mom


def _corner_masses(x, nr, nz, m_el, alive):
    """Each element's mass shared over its corners by corner volume (a quarter each for an
    eroded element, whose volume may be ≤ 0: it is the same before and after a remap)."""
    cv = corner_volumes(x, nr, nz)
    if alive is None or alive.all():
        return (m_el / cv.sum(axis=1))[:, None] * cv
    cv = np.where(alive[:, None], cv, 1.0)
    return (m_el / cv.sum(axis=1))[:, None] * cv


def remap(x_old, x_new, nr, nz, order, m_el, internal, nodal_mass, v, on_axis, on_wall=None, alive=None):
    """Remap the whole state from x_old to x_new (node positions, same topology).

    m_el, internal: element mass and internal energy (grid element order); nodal_mass, v:
    nodal lumped mass and velocity. The nodes receive the *change* of their elements'
    gathered momentum, M'v' = Mv + G(P')−G(P), and take the new mesh's lumped masses,
    M' = G(m'), so Σ M v and Σ M = Σ m are conserved, and where M = G(m) (the lumped mass of
    the old mesh) a mesh that did not move keeps every velocity and a uniform velocity stays
    uniform. The boundary conditions hold after it as before: v_r = 0 on the axis, and a
    node resting on the wall (`on_wall`) keeps its normal velocity, for the wall takes the
    normal momentum (an averaged v_z there would lift the node off, and the next step's
    pressure would slam it back, the contact counting the energy as lost). Returns
    (m_el, internal, nodal_mass, v, remap_energy): the kinetic energy the momentum remap
    loses (the boundary conditions' share included) is added to the internal
    energy in proportion to element mass; `remap_energy` is what could not be balanced so
    (a kinetic-energy gain), to be recorded as energy.remap."""
    n_nodes = len(v)
    kinetic_before = 0.5 * float((nodal_mass * (v * v).sum(axis=1)).sum())
    cm_old = _corner_masses(x_old, nr, nz, m_el, alive)
    p_el = element_momenta(v, cm_old, order)
    m_new, u_new, p_new = remap_element_fields(x_old, x_new, nr, nz, m_el, internal, p_el, alive)
    cm_new = _corner_masses(x_new, nr, nz, m_new, alive)
    mass_old_g, mom_old_g = gather(p_el, m_el, cm_old, order, n_nodes)
    mass_new_g, mom_new_g = gather(p_new, m_new, cm_new, order, n_nodes)
    # The nodal masses become the new mesh's lumped masses G(m'): the increment M + G(m') − G(m)
    # alone drifts from them as the mesh deforms between rezones, and an axis node in
    # cavitated foam was left with 1/300 of its elements' share (its next steps unstable).
    mass_new = mass_new_g
    v_new = (nodal_mass[:, None] * v + (mom_new_g - mom_old_g)) / mass_new[:, None]
    v_new[on_axis, 0] = 0.0
    if on_wall is not None:
        v_new[on_wall, 1] = v[on_wall, 1]
    u_new, remap_energy = balance_kinetic_loss(kinetic_before, mass_new, v_new, m_new, u_new, alive)
    return m_new, u_new, mass_new, v_new, remap_energy


def balance_kinetic_loss(kinetic_before, nodal_mass, v, m_el, internal, alive=None):
    """The kinetic energy a remap lost, added to the internal energy in proportion to element
    mass (of the `alive` elements: an eroded one holds none); a gain cannot be taken from
    cold elements and is returned as the remap's energy. Returns (internal, remap_energy)."""
    lost = kinetic_before - 0.5 * float((nodal_mass * (v * v).sum(axis=1)).sum())
    if lost >= 0.0:
        share = m_el if alive is None else np.where(alive, m_el, 0.0)
        if share.sum() > 0.0:
            return internal + lost * share / share.sum(), 0.0
    return internal, lost


@njit(cache=True)
def _inverse_bilinear(x, nodes, point):
    """(ξ, η) of `point` in the quad of `nodes` (counter-clockwise, corners at (−1,−1), (1,−1),
    (1,1), (−1,1)) by Newton's method; (nan, nan) when it does not converge."""
    xi_c = (-1.0, 1.0, 1.0, -1.0)
    eta_c = (-1.0, -1.0, 1.0, 1.0)
    xi = 0.0
    eta = 0.0
    for _ in range(30):
        r = -point[0]
        z = -point[1]
        a11 = a12 = a21 = a22 = 0.0
        for a in range(4):
            n_a = 0.25 * (1 + xi_c[a] * xi) * (1 + eta_c[a] * eta)
            d_xi = 0.25 * xi_c[a] * (1 + eta_c[a] * eta)
            d_eta = 0.25 * eta_c[a] * (1 + xi_c[a] * xi)
            r += n_a * x[nodes[a], 0]
            z += n_a * x[nodes[a], 1]
            a11 += d_xi * x[nodes[a], 0]
            a12 += d_eta * x[nodes[a], 0]
            a21 += d_xi * x[nodes[a], 1]
            a22 += d_eta * x[nodes[a], 1]
        det = a11 * a22 - a12 * a21
        if det == 0.0:
            return math.nan, math.nan
        dxi = (a22 * r - a12 * z) / det
        deta = (a11 * z - a21 * r) / det
        xi -= dxi
        eta -= deta
        if abs(dxi) + abs(deta) < 1e-14:
            return xi, eta
    return math.nan, math.nan


@njit(cache=True)
def locate(x, conn, point, guess, nr, nz):
    """The element holding `point` and the bilinear weights of its nodes (conn order): the
    probes of an ALE run are tracers, carried by the mesh between rezones and found again in
    the new mesh after each. Searches outwards from element `guess`, ring by ring, so every
    element is tried; a point in none (on the free surface, rounded just outside) gets the
    element whose (ξ, η) is least outside [−1, 1]²; (−1, weights 0) only if no Newton solve
    converged."""
    # A guess from another grid (a remesh) is clamped into this one.
    gi, gj = min(max(guess // nz, 0), nr - 1), guess % nz
    weights = np.zeros(4)
    best = -1
    best_excess = math.inf
    for ring in range(max(nr, nz) + 1):
        for i in range(max(gi - ring, 0), min(gi + ring + 1, nr)):
            for j in range(max(gj - ring, 0), min(gj + ring + 1, nz)):
                if max(abs(i - gi), abs(j - gj)) != ring:
                    continue
                e = i * nz + j
                xi, eta = _inverse_bilinear(x, conn[e], point)
                if not (math.isfinite(xi) and math.isfinite(eta)):
                    continue
                excess = max(abs(xi), abs(eta)) - 1.0
                if excess < best_excess:
                    best_excess = excess
                    best = e
                    for a, (sx, sy) in enumerate(((-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0))):
                        weights[a] = 0.25 * (1 + sx * xi) * (1 + sy * eta)
        if best_excess <= 1e-9:
            return best, weights
    return best, weights


@njit(cache=True)
def max_swept_fraction(x_old, x_new, nr, nz):
    """The largest |swept volume| of an interior face over the smaller of its two elements:
    the remap's Courant number, which must stay well below 1 for the upwind fluxes to come
    from the element they are taken from."""
    vol, _ = element_moments(x_old, nr, nz)
    faces = interior_faces(nr, nz)
    worst = 0.0
    for f in range(faces.shape[0]):
        left, right, p, q = faces[f, 0], faces[f, 1], faces[f, 2], faces[f, 3]
        dv, _, _ = _swept(x_old, x_new, p, q)
        smaller = min(vol[left], vol[right])
        if dv != 0.0 and smaller > 0.0:   # an eroded element's faces do not move
            worst = max(worst, abs(dv) / smaller)
    return worst
