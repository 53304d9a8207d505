"""Ensemble members (design §6 "Ensembles"): the same case, its initial positions moved by a
perturbation far below any physical length, so that the spread of the members measures how
much of a result round-off decides.

Member 0 is the case itself. Member k ≥ 1 moves every coordinate of every initial point
(the SPH's particles, the FEM's mesh nodes) by a uniform draw in ±ε·Δ, with ε the case's
`ensemble.perturbation` (default 1e-9) and Δ the method's spacing, from NumPy's PCG64 seeded
with k: the same member is the same run, on any machine. A coordinate a constraint fixes is
not moved: r on the axis (r = 0), and, for the mesh, z on the wall (z = 0).
"""
from __future__ import annotations

import numpy as np


def perturbed(points, spacing: float, member: int, size: float, held=None):
    """A copy of `points` (N, D) moved for ensemble member `member` (module docstring);
    `held` (N, D) of bool marks the coordinates that stay. Member 0: an unchanged copy."""
    out = np.array(points, dtype=np.float64, copy=True)
    if member == 0:
        return out
    draw = np.random.default_rng(member).uniform(-1.0, 1.0, size=out.shape)
    move = size * spacing * draw
    if held is not None:
        move[held] = 0.0
    return out + move
