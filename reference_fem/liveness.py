"""Which elements still carry the body (ALE erosion, design §5), as one object the step asks
instead of branching on a mask at every use."""
from __future__ import annotations

import math

import numpy as np

from .integrate import count_unsound


class Liveness:
    """Which elements still carry the body (ALE erosion, design §5) and what a step does with
    the others: an eroded element has no stress, no density in the records, no hourglass
    force and no volume rate, and is never judged for inversion or unsoundness. With every
    element alive each method is the plain expression, so a run without erosion computes
    exactly what it would without this object."""

    def __init__(self, alive):
        self.alive = alive
        self.dead = None if alive.all() else ~alive

    def validity(self, invalid):
        """The inversion measure, +inf where an element is eroded (it may be folded)."""
        return invalid if self.dead is None else np.where(self.dead, math.inf, invalid)

    def density(self, m_el, volume, rho0):
        """m_e / V, and ρ0 where an element is eroded (its volume may be ≤ 0: the EOS sees it at rest)."""
        if self.dead is None:
            return m_el / volume
        return np.where(self.dead, rho0, m_el / np.where(self.dead, 1.0, volume))

    def divisor(self, volume):
        """The volume to divide a rate by: 1 where an element is eroded."""
        return volume if self.dead is None else np.where(self.dead, 1.0, volume)

    def zero(self, *arrays):
        """Set the eroded elements' entries of each per-element array to 0, in place."""
        if self.dead is not None:
            for a in arrays:
                a[self.dead] = 0.0

    def unsound(self, x, v, E, rho, p) -> int:
        """Non-finite or non-positive values among the nodes and the live elements."""
        if self.dead is None:
            return count_unsound(x, v, E, rho, p)
        return count_unsound(x, v, E[self.alive], rho[self.alive], p[self.alive])
