"""Remesh for the FEM's ALE mode (design §5): a new logical grid over the same body, the state
carried over by an overlap remap.

Why: the rezone of `ale.py` keeps the grid's nr × nz. As the column turns into the sheet,
every one of the nz layers that starts on the axis passes through the neck at the foot of
the column, so the neck's elements thin until the stable Δt collapses and one inverts (the
paper mesh stops at 44.8 µs so). A remesh trades layers for columns: the new grid
nr' × nz' ≈ nr·nz has the counts that make the average element square (`remeshed_shape`).

New mesh (`remeshed_nodes`): the old grid is a map from logical (ξ, η) ∈ [0, nr] × [0, nz]
to (r, z), bilinear in each element. The new nodes are that map at uniform logical spacing,
so the body's boundary is the old boundary polyline (the shape is unchanged but for the
chords between resampled surface nodes) and no element is inverted; Winslow smoothing
(`ale.smooth_mesh`) then evens it out.

Remap (`overlap_remap`): each new element receives, from every old element it overlaps,
the integral of that element's limited linear reconstruction over the intersection polygon
(Dukowicz & Kodis 1987 in r-weighted volumes; the intersection of two convex quads by
Sutherland–Hodgman clipping). What an old element gives is scaled so that it is exactly
what it held (mass multiplicatively, energy and momentum by the residual shared in
proportion to mass), so mass, energy and momentum are conserved to round-off even where
the new boundary's chords leave a sliver of an old element uncovered. On nodes: element
momenta from corner masses are remapped with the element fields; the new nodes take the old
velocity interpolated where they stand, corrected so that their momenta add up to the
remapped element momenta (`overlap_remap`); the kinetic energy lost goes back as internal
energy.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .ale import (_polygon_moments, balance_kinetic_loss, corner_volumes, element_moments, element_momenta, gather,
                  limited_gradients, locate)
from .grid import grid_order


def remeshed_shape(x, nr, nz, min_cells=4):
    """(nr', nz') with nr'·nz' ≈ nr·nz and square elements on average: with a = the geometric
    mean over elements of (edge length along i)/(edge length along j), multiplying the i
    divisions by k = √a and dividing the j divisions by k makes a → 1."""
    p = x.reshape(nr + 1, nz + 1, 2)
    along_i = np.linalg.norm(p[1:, :, :] - p[:-1, :, :], axis=2)     # (nr, nz+1)
    along_j = np.linalg.norm(p[:, 1:, :] - p[:, :-1, :], axis=2)     # (nr+1, nz)
    li = 0.5 * (along_i[:, 1:] + along_i[:, :-1])
    lj = 0.5 * (along_j[1:, :] + along_j[:-1, :])
    k = math.sqrt(math.exp(float(np.mean(np.log(np.maximum(li, 1e-300) / np.maximum(lj, 1e-300))))))
    n = nr * nz
    nr_new = int(np.clip(round(nr * k), min_cells, n // min_cells))
    nz_new = int(max(min_cells, round(n / nr_new)))
    return nr_new, nz_new


@njit(cache=True)
def _map_logical(x, nr, nz, xi, eta):
    """The old grid's bilinear map at logical (ξ, η) ∈ [0, nr] × [0, nz]."""
    i = min(int(xi), nr - 1)
    j = min(int(eta), nz - 1)
    a = xi - i
    b = eta - j
    n00, n10 = i * (nz + 1) + j, (i + 1) * (nz + 1) + j
    n11, n01 = n10 + 1, n00 + 1
    r = (1 - a) * (1 - b) * x[n00, 0] + a * (1 - b) * x[n10, 0] + a * b * x[n11, 0] + (1 - a) * b * x[n01, 0]
    z = (1 - a) * (1 - b) * x[n00, 1] + a * (1 - b) * x[n10, 1] + a * b * x[n11, 1] + (1 - a) * b * x[n01, 1]
    return r, z


@njit(cache=True)
def remeshed_nodes(x, nr, nz, nr_new, nz_new):
    """Nodes of the nr_new × nz_new grid at uniform logical spacing of the old grid's map
    (node (I, J) at I·(nz_new+1) + J); boundary nodes land on the old boundary polylines."""
    y = np.empty(((nr_new + 1) * (nz_new + 1), 2))
    for i in range(nr_new + 1):
        for j in range(nz_new + 1):
            r, z = _map_logical(x, nr, nz, i * nr / nr_new, j * nz / nz_new)
            y[i * (nz_new + 1) + j, 0] = r
            y[i * (nz_new + 1) + j, 1] = z
    return y


@njit(cache=True, inline="always")
def _quad(x, nz, e, pr, pz):
    """Corners of grid element e (CCW: (i,j), (i+1,j), (i+1,j+1), (i,j+1)) into pr, pz."""
    i, j = e // nz, e % nz
    nodes = (i * (nz + 1) + j, (i + 1) * (nz + 1) + j, (i + 1) * (nz + 1) + j + 1, i * (nz + 1) + j + 1)
    for a in range(4):
        pr[a] = x[nodes[a], 0]
        pz[a] = x[nodes[a], 1]


@njit(cache=True)
def _clip_by_convex(sr, sz, n, cr, cz, out_r, out_z):
    """Sutherland–Hodgman: polygon (sr, sz)[:n] clipped by the convex CCW quad (cr, cz);
    the result in out_r, out_z, its vertex count returned."""
    br = sr.copy()
    bz = sz.copy()
    m = n
    for k in range(4):
        ar, az = cr[k], cz[k]
        er, ez = cr[(k + 1) % 4] - ar, cz[(k + 1) % 4] - az
        cnt = 0
        for v in range(m):
            pr, pz = br[v], bz[v]
            qr, qz = br[(v + 1) % m], bz[(v + 1) % m]
            dp = er * (pz - az) - ez * (pr - ar)
            dq = er * (qz - az) - ez * (qr - ar)
            if dp >= 0.0:
                out_r[cnt] = pr
                out_z[cnt] = pz
                cnt += 1
            if (dp >= 0.0) != (dq >= 0.0):
                f = dp / (dp - dq)
                out_r[cnt] = pr + f * (qr - pr)
                out_z[cnt] = pz + f * (qz - pz)
                cnt += 1
        m = cnt
        if m == 0:
            return 0
        for v in range(m):
            br[v] = out_r[v]
            bz[v] = out_z[v]
    return m


@njit(cache=True)
def overlap_pairs(x_old, nr, nz, x_new, nr_new, nz_new):
    """Every (new element, old element) pair that overlaps, with the intersection's volume and
    first moments: arrays new, old, dv, m_r, m_z. Old elements are binned on a uniform grid of
    their bounding boxes, so each new element clips only the old ones near it."""
    n_old = nr * nz
    n_new = nr_new * nz_new
    lo_r = min(x_old[:, 0].min(), x_new[:, 0].min())
    lo_z = min(x_old[:, 1].min(), x_new[:, 1].min())
    hi_r = max(x_old[:, 0].max(), x_new[:, 0].max())
    hi_z = max(x_old[:, 1].max(), x_new[:, 1].max())
    nb = max(1, int(math.sqrt(n_old)))
    wr = (hi_r - lo_r) / nb * (1 + 1e-12) + 1e-300
    wz = (hi_z - lo_z) / nb * (1 + 1e-12) + 1e-300
    pr = np.empty(4)
    pz = np.empty(4)
    box = np.empty((n_old, 4), dtype=np.int64)
    count = np.zeros(nb * nb + 1, dtype=np.int64)
    for e in range(n_old):
        _quad(x_old, nz, e, pr, pz)
        box[e, 0] = int((pr.min() - lo_r) / wr)
        box[e, 1] = min(int((pr.max() - lo_r) / wr), nb - 1)
        box[e, 2] = int((pz.min() - lo_z) / wz)
        box[e, 3] = min(int((pz.max() - lo_z) / wz), nb - 1)
        for a in range(box[e, 0], box[e, 1] + 1):
            for b in range(box[e, 2], box[e, 3] + 1):
                count[a * nb + b + 1] += 1
    start = np.cumsum(count)
    fill = start[:-1].copy()
    members = np.empty(start[-1], dtype=np.int64)
    for e in range(n_old):
        for a in range(box[e, 0], box[e, 1] + 1):
            for b in range(box[e, 2], box[e, 3] + 1):
                members[fill[a * nb + b]] = e
                fill[a * nb + b] += 1
    seen = np.full(n_old, -1, dtype=np.int64)
    cap = 16 * n_new + 16
    out_new = np.empty(cap, dtype=np.int64)
    out_old = np.empty(cap, dtype=np.int64)
    out_m = np.empty((cap, 3))
    k = 0
    qr = np.empty(4)
    qz = np.empty(4)
    sr = np.empty(16)
    sz = np.empty(16)
    cr = np.empty(16)
    cz = np.empty(16)
    for f in range(n_new):
        _quad(x_new, nz_new, f, qr, qz)
        a0 = max(0, int((qr.min() - lo_r) / wr))
        a1 = min(int((qr.max() - lo_r) / wr), nb - 1)
        b0 = max(0, int((qz.min() - lo_z) / wz))
        b1 = min(int((qz.max() - lo_z) / wz), nb - 1)
        for a in range(a0, a1 + 1):
            for b in range(b0, b1 + 1):
                for s in range(start[a * nb + b], start[a * nb + b + 1]):
                    e = members[s]
                    if seen[e] == f:
                        continue
                    seen[e] = f
                    _quad(x_old, nz, e, pr, pz)
                    if pr.max() < qr.min() or pr.min() > qr.max() or pz.max() < qz.min() or pz.min() > qz.max():
                        continue
                    for v in range(4):
                        sr[v] = qr[v]
                        sz[v] = qz[v]
                    m = _clip_by_convex(sr, sz, 4, pr, pz, cr, cz)
                    if m < 3:
                        continue
                    dv, mr, mz = _polygon_moments(cr[:m], cz[:m])
                    if dv <= 0.0:
                        continue
                    if k == cap:
                        grow = 2 * cap
                        out_new = np.concatenate((out_new, np.empty(grow - cap, dtype=np.int64)))
                        out_old = np.concatenate((out_old, np.empty(grow - cap, dtype=np.int64)))
                        out_m = np.concatenate((out_m, np.empty((grow - cap, 3))))
                        cap = grow
                    out_new[k] = f
                    out_old[k] = e
                    out_m[k, 0] = dv
                    out_m[k, 1] = mr
                    out_m[k, 2] = mz
                    k += 1
    return out_new[:k], out_old[:k], out_m[:k, 0].copy(), out_m[:k, 1].copy(), out_m[:k, 2].copy()


def _conserving(flux, pair_old, pair_new, total_old, mass_flux, mass_given, n_new, uncovered_target):
    """Sum pair fluxes into new elements after adding to each pair its share (by mass) of the
    residual total_old − Σ flux of its old element, so each old element gives exactly what it
    held; old elements no pair covers give all of it to `uncovered_target`."""
    given = np.bincount(pair_old, weights=flux, minlength=len(total_old))
    share = np.where(mass_given[pair_old] > 0.0, mass_flux / np.where(mass_given > 0.0, mass_given, 1.0)[pair_old],
                     0.0)
    out = np.bincount(pair_new, weights=flux + (total_old - given)[pair_old] * share, minlength=n_new)
    lost = mass_given <= 0.0
    np.add.at(out, uncovered_target[lost], total_old[lost])
    return out


def overlap_remap_elements(x_old, nr, nz, x_new, nr_new, nz_new, mass, energy, momentum):
    """Element mass, internal energy and momentum (E,), (E,), (E, 2) of the old grid onto the
    new one (module docstring). First order (no gradients) if the second-order fluxes would
    leave a new element with non-positive mass or negative energy."""
    pair_new, pair_old, dv, m_r, m_z = overlap_pairs(x_old, nr, nz, x_new, nr_new, nz_new)
    vol, cen = element_moments(x_old, nr, nz)
    n_new = nr_new * nz_new
    _, cen_new = element_moments(x_new, nr_new, nz_new)
    covered = np.bincount(pair_old, minlength=nr * nz) > 0
    uncovered_target = np.zeros(nr * nz, dtype=np.int64)
    if not covered.all():
        from scipy.spatial import cKDTree
        uncovered_target[~covered] = cKDTree(cen_new).query(cen[~covered])[1]
    rho = mass / vol
    fields = (rho, energy / mass, momentum[:, 0] / mass, momentum[:, 1] / mass)
    off_r = m_r - dv * cen[pair_old, 0]
    off_z = m_z - dv * cen[pair_old, 1]
    for order in (2, 1):
        g = [limited_gradients(q, cen, nr, nz) if order == 2 else np.zeros((nr * nz, 2)) for q in fields]
        lin = [gq[pair_old, 0] * off_r + gq[pair_old, 1] * off_z for gq in g]
        fm = rho[pair_old] * dv + lin[0]
        fe = fields[1][pair_old] * fm + rho[pair_old] * lin[1]
        fpr = fields[2][pair_old] * fm + rho[pair_old] * lin[2]
        fpz = fields[3][pair_old] * fm + rho[pair_old] * lin[3]
        given = np.bincount(pair_old, weights=fm, minlength=nr * nz)
        scale = np.where(given > 0.0, mass / np.where(given > 0.0, given, 1.0), 0.0)
        fm = fm * scale[pair_old]
        m_new = np.bincount(pair_new, weights=fm, minlength=n_new)
        np.add.at(m_new, uncovered_target[~covered], mass[~covered])
        given = mass * covered
        u_new = _conserving(fe, pair_old, pair_new, energy, fm, given, n_new, uncovered_target)
        p_new = np.column_stack([_conserving(fp, pair_old, pair_new, momentum[:, c], fm, given, n_new,
                                             uncovered_target) for c, fp in enumerate((fpr, fpz))])
        if (m_new > 0.0).all() and ((u_new >= 0.0).all() or (energy < 0.0).any()):
            break
    return m_new, u_new, p_new


@njit(cache=True)
def interpolate_nodal(x_old, conn_old, nr, nz, field, points):
    """A nodal field of the old grid (N, C) at `points` by its bilinear interpolation; each
    point is located (`ale.locate`) starting from the element of the one before, its
    neighbour in the new grid's node order."""
    out = np.zeros((points.shape[0], field.shape[1]))
    e = 0
    for k in range(points.shape[0]):
        e, w = locate(x_old, conn_old, points[k], max(e, 0), nr, nz)
        for a in range(4):
            for c in range(field.shape[1]):
                out[k, c] += w[a] * field[conn_old[e, a], c]
    return out


def overlap_remap(x_old, nr, nz, x_new, nr_new, nz_new, m_el, internal, nodal_mass, v, on_axis_new, on_wall_new):
    """The whole state from the old grid to the new one (module docstring). Returns
    (m_el, internal, nodal_mass, v, remap_energy) on the new grid, as `ale.remap` does: the
    axis nodes get v_r = 0; a new node resting on the wall (`on_wall_new`) takes the old
    velocity's v_z there (interpolated along the wall), for the wall holds its normal
    momentum; the kinetic energy lost goes into internal energy by mass, a gain is returned."""
    order_old = grid_order(nr, nz)
    order_new = grid_order(nr_new, nz_new)
    kinetic_before = 0.5 * float((nodal_mass * (v * v).sum(axis=1)).sum())
    cv_old = corner_volumes(x_old, nr, nz)
    cm_old = (m_el / cv_old.sum(axis=1))[:, None] * cv_old
    # Corner weights scaled so that Σ_e w_ea = M_a: the element momenta add up to Σ M v.
    gathered = np.bincount(order_old.ravel(), weights=cm_old.ravel(), minlength=len(v))
    w_old = cm_old * (nodal_mass / gathered)[order_old]
    p_el = element_momenta(v, w_old, order_old)
    m_new, u_new, p_new = overlap_remap_elements(x_old, nr, nz, x_new, nr_new, nz_new, m_el, internal, p_el)
    cv_new = corner_volumes(x_new, nr_new, nz_new)
    cm_new = (m_new / cv_new.sum(axis=1))[:, None] * cv_new
    # Velocity: the old field interpolated at the new nodes (second order), then corrected
    # by the gather of each new element's momentum deficit P'_e − Σ_a cm'_ea v_a, so that
    # Σ_a M'_a v'_a = Σ_e P'_e exactly (with M'_a = Σ_e cm'_ea); a grid remeshed onto itself
    # keeps its velocities, where gathering P'_e alone would average them.
    v_interp = interpolate_nodal(x_old, order_old, nr, nz, v, x_new)
    deficit = p_new - element_momenta(v_interp, cm_new, order_new)
    mass_new, correction = gather(deficit, m_new, cm_new, order_new, len(x_new))
    v_new = v_interp + correction / mass_new[:, None]
    v_new[on_axis_new, 0] = 0.0
    v_new[on_wall_new, 1] = v_interp[on_wall_new, 1]
    u_new, remap_energy = balance_kinetic_loss(kinetic_before, mass_new, v_new, m_new, u_new)
    return m_new, u_new, mass_new, v_new, remap_energy
