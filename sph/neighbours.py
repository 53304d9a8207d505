"""Neighbour search: a cell list, then a CSR half neighbour list (design §4).

Cells are cubes of side 2·h_max (plus the Verlet skin), so every partner of a particle within
its support lies in the 27 cells around it: O(N). The list holds each pair once, under its
lower index: the rate kernels evaluate a pair once and give both partners their terms
(`rates`). It is built in a fixed order, so the kernels are deterministic.
"""
from __future__ import annotations

import math

import numba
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


def neighbour_list(position, h, n_query, cell_size, origin, dims, cell_start, order, expected_pairs=0):
    """Partners J > I with |x_I − x_J| < h_I + h_J (= 2·h̄_IJ) for each I < n_query.

    `position` and `h` hold the queried particles first, then any others (wall ghosts, which
    are thus partners of every queried particle near them and never query themselves).
    Returns (start, index): the partners of I are index[start[I]:start[I+1]].

    The search runs once when `expected_pairs` (e.g. the last list's length) leaves room
    enough; otherwise a first pass counts, and a second fills exactly.
    """
    n_blocks = max(1, min(n_query, 4 * numba.get_num_threads()))
    if expected_pairs > 0:
        # Room for 25 % more pairs than expected, shared among the blocks by particle count.
        room = np.full(n_blocks, int(1.25 * expected_pairs / n_blocks) + 64, dtype=np.int64)
    else:
        room = np.zeros(n_blocks, dtype=np.int64)
    start, index, fits = _search(position, h, n_query, cell_size, origin, dims, cell_start, order, room)
    if not fits:
        bounds = _block_bounds(n_query, n_blocks)
        room = start[bounds[1:]] - start[bounds[:-1]]   # the exact pairs of each block
        start, index, fits = _search(position, h, n_query, cell_size, origin, dims, cell_start, order, room)
    return start, index


@njit(cache=True)
def _block_bounds(n, n_blocks):
    bounds = np.empty(n_blocks + 1, dtype=np.int64)
    for k in range(n_blocks + 1):
        bounds[k] = n * k // n_blocks
    return bounds


@njit(cache=True, parallel=True)
def _search(position, h, n_query, cell_size, origin, dims, cell_start, order, room):
    """One pass of the search. Block k of the queried particles writes its pairs into its own
    stretch of `room[k]` entries, then the stretches are closed up into one CSR list.
    Returns (start, index, fits); when a block ran out of room, fits is False and only
    `start` (the counts) is valid."""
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
    n_blocks = room.shape[0]
    bounds = _block_bounds(n_query, n_blocks)
    offset = np.zeros(n_blocks + 1, dtype=np.int64)
    for k in range(n_blocks):
        offset[k + 1] = offset[k] + room[k]
    index = np.empty(offset[n_blocks], dtype=np.int32)   # 4 bytes a pair: memory
    count = np.zeros(n_query + 1, dtype=np.int64)
    for blk in prange(n_blocks):
        w = offset[blk]
        end_room = offset[blk + 1]
        for i in range(bounds[blk], bounds[blk + 1]):
            xi, yi, zi, hi = position[i, 0], position[i, 1], position[i, 2], h[i]
            cx = int((xi - origin[0]) / cell_size)
            cy = int((yi - origin[1]) / cell_size)
            cz = int((zi - origin[2]) / cell_size)
            own = (cx * dims[1] + cy) * dims[2] + cz
            k = 0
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
                                if w < end_room:
                                    index[w] = np.int32(j)
                                w += 1
                                k += 1
            count[i + 1] = k
    for i in range(n_query):
        count[i + 1] += count[i]
    fits = True
    for blk in range(n_blocks):
        if count[bounds[blk + 1]] - count[bounds[blk]] > room[blk]:
            fits = False
    if not fits:
        return count, index[:0], False
    # Close up the stretches, left to right (each moves left, so a forward copy is safe).
    for blk in range(1, n_blocks):
        src = offset[blk]
        dst = count[bounds[blk]]
        for s in range(count[bounds[blk + 1]] - dst):
            index[dst + s] = index[src + s]
    return count, index[:count[n_query]], True


@njit(cache=True, parallel=True)
def verlet_drift(x, x_build, h, h_build):
    """Largest displacement plus largest growth of h since the neighbour list was built."""
    moved = 0.0
    grown = 0.0
    for i in prange(h.shape[0]):   # max is exact: the parallel result is the serial one
        d = (x[i, 0] - x_build[i, 0]) ** 2 + (x[i, 1] - x_build[i, 1]) ** 2 + (x[i, 2] - x_build[i, 2]) ** 2
        moved = max(moved, d)
        grown = max(grown, h[i] - h_build[i])
    return math.sqrt(moved) + grown
