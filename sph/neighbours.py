"""Neighbour search: a cell list, then a CSR half neighbour list (SPEC §4).

Cells are cubes of side 2·h_max (plus the Verlet skin), so every partner of a particle within
its support lies in the 27 cells around it: O(N). The list holds each pair once, under its
lower index: the rate kernels evaluate a pair once and give both partners their terms
(`rates`). It is built in a fixed order, so the kernels are deterministic.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True, inline="always")
def _cell_index(position, i, cell_size, origin, dims):
    ix = int((position[i, 0] - origin[0]) / cell_size)
    iy = int((position[i, 1] - origin[1]) / cell_size)
    iz = int((position[i, 2] - origin[2]) / cell_size)
    return (ix * dims[1] + iy) * dims[2] + iz


@njit(cache=True)
def build_cells(position, cell_size):
    """Counting sort of points into cells. Returns (origin, dims, cell_start, order)."""
    n = position.shape[0]
    origin = np.empty(3)
    dims = np.empty(3, dtype=np.int64)
    for d in range(3):
        lo = position[0, d]
        hi = position[0, d]
        for i in range(n):
            lo = min(lo, position[i, d])
            hi = max(hi, position[i, d])
        origin[d] = lo
        dims[d] = int((hi - lo) / cell_size) + 1
    n_cells = dims[0] * dims[1] * dims[2]
    cell_of = np.empty(n, dtype=np.int64)
    count = np.zeros(n_cells + 1, dtype=np.int64)
    for i in range(n):
        c = _cell_index(position, i, cell_size, origin, dims)
        cell_of[i] = c
        count[c + 1] += 1
    for c in range(n_cells):
        count[c + 1] += count[c]
    cell_start = count.copy()
    fill = count[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = cell_of[i]
        order[fill[c]] = i
        fill[c] += 1
    return origin, dims, cell_start, order


@njit(cache=True, parallel=True)
def neighbour_list(position, h, n_query, cell_size, origin, dims, cell_start, order):
    """Partners J > I with |x_I − x_J| < h_I + h_J (= 2·h̄_IJ) for each I < n_query.

    `position` and `h` hold the queried particles first, then any others (wall ghosts, which
    are thus partners of every queried particle near them and never query themselves).
    Returns (start, index): the partners of I are index[start[I]:start[I+1]].
    """
    # When the queried particles are stored in cell order (the solver stores them so), every
    # queried J in an earlier cell than I's has J < I: such a cell offers only its ghosts,
    # which the counting sort lists after its queried particles. Skipping the rest halves
    # the distance tests and leaves the list unchanged.
    cell_sorted = True
    previous = -1
    for i in range(n_query):
        c = _cell_index(position, i, cell_size, origin, dims)
        if c < previous:
            cell_sorted = False
            break
        previous = c
    count = np.zeros(n_query + 1, dtype=np.int64)
    for pass_ in range(2):
        if pass_ == 1:
            for i in range(n_query):
                count[i + 1] += count[i]
            index = np.empty(count[n_query], dtype=np.int32)   # 4 bytes a pair: memory
        else:
            index = np.empty(0, dtype=np.int32)
        for i in prange(n_query):
            xi, yi, zi, hi = position[i, 0], position[i, 1], position[i, 2], h[i]
            cx = int((xi - origin[0]) / cell_size)
            cy = int((yi - origin[1]) / cell_size)
            cz = int((zi - origin[2]) / cell_size)
            own = (cx * dims[1] + cy) * dims[2] + cz
            k = count[i] if pass_ == 1 else 0
            for ax in range(max(cx - 1, 0), min(cx + 2, dims[0])):
                for ay in range(max(cy - 1, 0), min(cy + 2, dims[1])):
                    for az in range(max(cz - 1, 0), min(cz + 2, dims[2])):
                        c = (ax * dims[1] + ay) * dims[2] + az
                        first, end = cell_start[c], cell_start[c + 1]
                        if cell_sorted and c < own:
                            while end > first and order[end - 1] >= n_query:
                                end -= 1
                            first, end = end, cell_start[c + 1]
                        for s in range(first, end):
                            j = order[s]
                            if j <= i:
                                continue
                            dx = xi - position[j, 0]
                            dy = yi - position[j, 1]
                            dz = zi - position[j, 2]
                            reach = hi + h[j]
                            if dx * dx + dy * dy + dz * dz < reach * reach:
                                if pass_ == 1:
                                    index[k] = np.int32(j)
                                k += 1
            if pass_ == 0:
                count[i + 1] = k
    return count, index
