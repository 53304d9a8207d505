"""Boundary conditions (design §5): v_r = 0 on the axis; the wall z = 0 as a unilateral,
frictionless contact — a node that would cross it is stopped on it, and may lift off later.
With `impact.wall = "bilateral"` a node that has reached the wall stays on it (the wall
holds liquid in tension too), and slides along it freely.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def apply_constraints(x, v_half, dt, on_axis, radial_fixed, wall_pulls):
    """Constrain v^{n+1/2} in place; returns the velocity change the wall gave each node (z)."""
    n = x.shape[0]
    wall_dv = np.zeros(n)
    for i in range(n):
        if on_axis[i] or radial_fixed:
            v_half[i, 0] = 0.0
        z_next = x[i, 1] + dt * v_half[i, 1]
        if z_next < 0.0 or (wall_pulls and x[i, 1] <= 0.0):
            v_new = -x[i, 1] / dt          # land exactly on the wall, not through it
            wall_dv[i] = v_new - v_half[i, 1]
            v_half[i, 1] = v_new
    return wall_dv
