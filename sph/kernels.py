"""Smoothing kernels, normalised in 3D, support radius 2h (SPEC §2 item 1, §4).

Each kernel is a Numba scalar function of (q = r/h, h); a solver selects one by its id so
the rate kernels take a plain integer rather than a function object.
"""
from __future__ import annotations

import math

from numba import njit

KERNEL_IDS = {"quadratic": 0, "cubic_spline": 1, "wendland_c2": 2}
SUPPORT = 2.0  # every kernel here vanishes for q >= 2


@njit(cache=True, inline="always")
def kernel_value(q, h, kernel_id):
    """W(q, h). Quadratic: Johnson et al. (1996) normalised in 3D, SPEC §2.1."""
    if q >= 2.0:
        return 0.0
    if kernel_id == 0:
        return 5.0 / (4.0 * math.pi * h ** 3) * (3.0 / 16.0 * q * q - 0.75 * q + 0.75)
    if kernel_id == 1:
        sigma = 1.0 / (math.pi * h ** 3)
        if q < 1.0:
            return sigma * (1.0 - 1.5 * q * q + 0.75 * q ** 3)
        return sigma * 0.25 * (2.0 - q) ** 3
    s = 1.0 - 0.5 * q
    return 21.0 / (16.0 * math.pi * h ** 3) * s ** 4 * (2.0 * q + 1.0)


@njit(cache=True, inline="always")
def kernel_dwdr(q, h, kernel_id):
    """dW/dr at q = r/h. Quadratic: 5/(4πh⁴)(3q/8 − 3/4), SPEC §2.1."""
    if q >= 2.0:
        return 0.0
    if kernel_id == 0:
        return 5.0 / (4.0 * math.pi * h ** 4) * (0.375 * q - 0.75)
    if kernel_id == 1:
        sigma = 1.0 / (math.pi * h ** 4)
        if q < 1.0:
            return sigma * (-3.0 * q + 2.25 * q * q)
        return -sigma * 0.75 * (2.0 - q) ** 2
    s = 1.0 - 0.5 * q
    return 21.0 / (16.0 * math.pi * h ** 4) * (-5.0 * q) * s ** 3
