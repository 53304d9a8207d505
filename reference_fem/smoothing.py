"""The ALE rezone's mesh (design §5 "ALE"): the quality measure (the smallest scaled corner
Jacobian) and Winslow's equipotential smoothing of the r–z grid.

Interior nodes move to Winslow's solution; axis nodes slide along r = 0 and nodes resting on
the wall along z = 0 (each towards the mean of its two neighbours on that line); free-surface
nodes move part way towards an even spacing along the surface (`surface_weight`); nodes of
eroded elements stay (`fixed`), and only live elements count for the quality. Node (i, j) is
i·(nz+1) + j and element (i, j) is i·nz + j, i along r, j along z (reference_fem/grid.py).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _element_quality(x, nz, i, j):
    """Element (i, j)'s smallest scaled corner Jacobian J/(|e1||e2|): 1 for a rectangle, 0
    for a degenerate corner, < 0 inverted."""
    nodes = (i * (nz + 1) + j, (i + 1) * (nz + 1) + j, (i + 1) * (nz + 1) + j + 1, i * (nz + 1) + j + 1)
    worst = math.inf
    for a in range(4):
        p, nx, pv = nodes[a], nodes[(a + 1) % 4], nodes[(a + 3) % 4]
        e1r, e1z = x[nx, 0] - x[p, 0], x[nx, 1] - x[p, 1]
        e2r, e2z = x[pv, 0] - x[p, 0], x[pv, 1] - x[p, 1]
        den = math.hypot(e1r, e1z) * math.hypot(e2r, e2z)
        worst = min(worst, (e1r * e2z - e1z * e2r) / den if den > 0.0 else -1.0)
    return worst


@njit(cache=True)
def _min_scaled_jacobian(x, nr, nz, alive):
    worst = math.inf
    for i in range(nr):
        for j in range(nz):
            if alive[i * nz + j]:
                worst = min(worst, _element_quality(x, nz, i, j))
    return worst


def min_scaled_jacobian(x, nr, nz, alive=None):
    """The mesh quality the rezone watches: the worst `_element_quality` of the elements
    still in the body (`alive`, default all; eroded ones carry no stress and may fold)."""
    return _min_scaled_jacobian(x, nr, nz, np.ones(nr * nz, dtype=np.bool_) if alive is None else alive)


@njit(cache=True)
def _node_quality(y, nr, nz, i, j, alive):
    """The worst `_element_quality` of the (up to 4) live elements around node (i, j)."""
    worst = math.inf
    for ei in range(max(i - 1, 0), min(i + 1, nr)):
        for ej in range(max(j - 1, 0), min(j + 1, nz)):
            if alive[ei * nz + ej]:
                worst = min(worst, _element_quality(y, nz, ei, ej))
    return worst


@njit(cache=True)
def _redistribute_surface(y, nodes, nr, nz, floor, weight, height_weight, fixed, alive):
    """Move the inner nodes of a free-surface polyline (node indices in order, ends fixed)
    towards equal spacing along the polyline itself, so the shape is unchanged; each move
    kept only if the node's elements stay ≥ min(before, floor) in quality. The spacing is
    equal in (1 − height_weight)·(arc length)/(total) + height_weight·(∫|dz|)/(total): by
    height, the outer side lays fewer nodes along a sheet lying on the wall, so fewer layers
    pass through the sheet's neck and its elements stay thicker. `fixed` nodes stay."""
    n = nodes.shape[0]
    arc = np.zeros(n)
    rise = np.zeros(n)
    for k in range(1, n):
        arc[k] = arc[k - 1] + math.hypot(y[nodes[k], 0] - y[nodes[k - 1], 0], y[nodes[k], 1] - y[nodes[k - 1], 1])
        rise[k] = rise[k - 1] + abs(y[nodes[k], 1] - y[nodes[k - 1], 1])
    if arc[n - 1] <= 0.0:
        return
    # s: the arc length itself where height_weight = 0; a monotone blend, ends 0 and arc[n−1].
    s = np.empty(n)
    for k in range(n):
        s[k] = (1.0 - height_weight) * arc[k] + (height_weight * rise[k] / rise[n - 1] * arc[n - 1]
                                                  if rise[n - 1] > 0.0 else height_weight * arc[k])
    pts = np.empty((n, 2))
    for k in range(n):
        pts[k, 0] = y[nodes[k], 0]
        pts[k, 1] = y[nodes[k], 1]
    seg = 0
    for k in range(1, n - 1):
        target = (1.0 - weight) * s[k] + weight * s[n - 1] * k / (n - 1)
        while seg < n - 2 and s[seg + 1] < target:
            seg += 1
        while seg > 0 and s[seg] > target:
            seg -= 1
        length = s[seg + 1] - s[seg]
        f = (target - s[seg]) / length if length > 0.0 else 0.0
        f = min(max(f, 0.0), 1.0)
        node = nodes[k]
        if fixed[node]:
            continue
        i, j = node // (nz + 1), node % (nz + 1)
        old_r, old_z = y[node, 0], y[node, 1]
        before = _node_quality(y, nr, nz, i, j, alive)
        y[node, 0] = pts[seg, 0] + f * (pts[seg + 1, 0] - pts[seg, 0])
        y[node, 1] = pts[seg, 1] + f * (pts[seg + 1, 1] - pts[seg, 1])
        if _node_quality(y, nr, nz, i, j, alive) < min(before, floor):
            y[node, 0] = old_r
            y[node, 1] = old_z


def smooth_mesh(x, nr, nz, sweeps, wall_tol=0.0, floor=0.0, surface_weight=0.0, height_weight=0.0,
                fixed=None, alive=None):
    """Winslow (equipotential) smoothing, `sweeps` Gauss–Seidel sweeps: interior nodes move
    to Winslow's average of their 3×3 stencil; axis nodes slide along r = 0, and wall nodes
    (z ≤ wall_tol, with both wall neighbours on the wall too) along it, to the mean of their
    two neighbours on that line; free-surface nodes and the corners stay. A move is kept
    only if the worst scaled Jacobian of the node's elements stays ≥ min(before, floor), so
    the smoothing never inverts or spoils an element (the ones on the free surface, whose
    outer nodes do not move, included). With `surface_weight` > 0 the free-surface nodes of
    the outer side (i = nr) and the top (j = nz) first move that far towards equal arc-length
    spacing along their own polylines (design §5: the shape is unchanged), the outer side's
    spacing blended towards equal height by `height_weight` (`_redistribute_surface`).

    With erosion (run.py), the nodes of eroded elements are `fixed`, so no face of an eroded
    element sweeps anything and the remap leaves it alone, and only the `alive` elements'
    quality counts."""
    fixed = np.zeros(len(x), dtype=np.bool_) if fixed is None else fixed
    alive = np.ones(nr * nz, dtype=np.bool_) if alive is None else alive
    return _smooth_mesh(x, nr, nz, sweeps, wall_tol, floor, surface_weight, height_weight, fixed, alive)


@njit(cache=True)
def _smooth_mesh(x, nr, nz, sweeps, wall_tol, floor, surface_weight, height_weight, fixed, alive):
    y = x.copy()
    if surface_weight > 0.0:
        outer = np.array([nr * (nz + 1) + j for j in range(nz + 1)], dtype=np.int64)
        top = np.array([i * (nz + 1) + nz for i in range(nr + 1)], dtype=np.int64)
        _redistribute_surface(y, outer, nr, nz, floor, surface_weight, height_weight, fixed, alive)
        _redistribute_surface(y, top, nr, nz, floor, surface_weight, 0.0, fixed, alive)
    for _ in range(sweeps):
        for i in range(nr + 1):
            for j in range(nz + 1):
                k = i * (nz + 1) + j
                if fixed[k]:
                    continue
                old_r, old_z = y[k, 0], y[k, 1]
                if 0 < i < nr and 0 < j < nz:
                    e, w = (i + 1) * (nz + 1) + j, (i - 1) * (nz + 1) + j
                    n, s = k + 1, k - 1
                    ne, nw, se, sw = e + 1, w + 1, e - 1, w - 1
                    xr = 0.5 * (y[e, 0] - y[w, 0])
                    zr = 0.5 * (y[e, 1] - y[w, 1])
                    xs = 0.5 * (y[n, 0] - y[s, 0])
                    zs = 0.5 * (y[n, 1] - y[s, 1])
                    alpha = xs * xs + zs * zs
                    beta = xr * xs + zr * zs
                    gamma = xr * xr + zr * zr
                    den = 2.0 * (alpha + gamma)
                    if den <= 0.0:
                        continue
                    new_r = (alpha * (y[e, 0] + y[w, 0]) + gamma * (y[n, 0] + y[s, 0])
                             - 0.5 * beta * (y[ne, 0] - y[se, 0] - y[nw, 0] + y[sw, 0])) / den
                    new_z = (alpha * (y[e, 1] + y[w, 1]) + gamma * (y[n, 1] + y[s, 1])
                             - 0.5 * beta * (y[ne, 1] - y[se, 1] - y[nw, 1] + y[sw, 1])) / den
                elif i == 0 and 0 < j < nz:
                    new_r, new_z = old_r, 0.5 * (y[k - 1, 1] + y[k + 1, 1])
                elif j == 0 and 0 < i < nr:
                    w, e = (i - 1) * (nz + 1), (i + 1) * (nz + 1)
                    if not (y[k, 1] <= wall_tol and y[w, 1] <= wall_tol and y[e, 1] <= wall_tol):
                        continue
                    new_r, new_z = 0.5 * (y[w, 0] + y[e, 0]), old_z
                else:
                    continue
                if new_r == old_r and new_z == old_z:
                    continue
                before = _node_quality(y, nr, nz, i, j, alive)
                y[k, 0] = new_r
                y[k, 1] = new_z
                if _node_quality(y, nr, nz, i, j, alive) < min(before, floor):
                    y[k, 0] = old_r
                    y[k, 1] = old_z
    return y
