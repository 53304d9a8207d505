"""The body still joined to the axis (design §4 shape measures): particles linked by
overlapping supports, found by union–find over the neighbour pairs, and its extent; the rest
is spray (`shape.detached_mass`)."""
from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def body_extent(x):
    """(largest distance from the axis, largest height) of the particles: the shape columns."""
    r2_max = 0.0
    z_max = -math.inf
    for i in range(x.shape[0]):
        r2_max = max(r2_max, x[i, 0] * x[i, 0] + x[i, 1] * x[i, 1])
        z_max = max(z_max, x[i, 2])
    return math.sqrt(r2_max), z_max


@njit(cache=True)
def _root(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]   # path halving
        i = parent[i]
    return i


@njit(cache=True)
def connected_body(x, h, m, start, index, support):
    """The body still connected to the axis (design §5 shape measures that spray does not
    decide): particles joined when they are within each other's kernel support (r < support·h̄),
    the component holding the particles near the axis (r < h). Returns (its largest r, its
    largest z, the mass fraction outside it)."""
    n = m.shape[0]
    parent = np.arange(n)
    for i in range(n):
        for s in range(start[i], start[i + 1]):
            j = index[s]
            if j >= n:
                continue                      # wall images join nothing
            dx = x[i, 0] - x[j, 0]
            dy = x[i, 1] - x[j, 1]
            dz = x[i, 2] - x[j, 2]
            reach = 0.5 * support * (h[i] + h[j])
            if dx * dx + dy * dy + dz * dz < reach * reach:
                a, b = _root(parent, i), _root(parent, j)
                if a != b:
                    parent[max(a, b)] = min(a, b)
    axis = -1
    for i in range(n):
        if x[i, 0] * x[i, 0] + x[i, 1] * x[i, 1] < h[i] * h[i]:
            if axis < 0:
                axis = _root(parent, i)
            else:
                a = _root(parent, i)
                if a != axis:
                    parent[max(a, axis)] = min(a, axis)
                    axis = min(a, axis)
    if axis < 0:
        return 0.0, 0.0, 1.0
    axis = _root(parent, axis)
    r_max = 0.0
    z_max = 0.0
    inside = 0.0
    total = 0.0
    for i in range(n):
        total += m[i]
        if _root(parent, i) == axis:
            inside += m[i]
            r_max = max(r_max, math.sqrt(x[i, 0] * x[i, 0] + x[i, 1] * x[i, 1]))
            z_max = max(z_max, x[i, 2])
    return r_max, z_max, 1.0 - inside / total
