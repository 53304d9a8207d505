"""Smoothing kernels, normalised in 3D, support radius 2h (design §2 item 1, §4).

Each kernel is a Numba scalar function of (q = r/h, h); a solver selects one by its id so
the rate kernels take a plain integer rather than a function object.
"""
from __future__ import annotations

import math

from numba import njit

KERNEL_IDS = {"quadratic": 0, "cubic_spline": 1, "wendland_c2": 2}
# The paper's eq. (11) as printed, 1/(πh³)(3q²/8 − 3q/2 + 3/2): 1.6 times the quadratic, so it
# integrates to 1.6 in 3D (design §2.1); sph.formulation = "paper_as_printed" only.
PRINTED_QUADRATIC = 3
SUPPORT = 2.0  # every kernel here vanishes for q >= 2


@njit(cache=True, inline="always")
def kernel_value_inv(q, hinv, kernel_id):
    """W(q) with hinv = 1/h (multiplications only, for the pair loops)."""
    if q >= 2.0:
        return 0.0
    h3 = hinv * hinv * hinv
    if kernel_id == 0:
        return 5.0 / (4.0 * math.pi) * h3 * (3.0 / 16.0 * q * q - 0.75 * q + 0.75)
    if kernel_id == 3:
        return h3 / math.pi * (0.375 * q * q - 1.5 * q + 1.5)
    if kernel_id == 1:
        if q < 1.0:
            return h3 / math.pi * (1.0 - 1.5 * q * q + 0.75 * q * q * q)
        s = 2.0 - q
        return h3 / math.pi * 0.25 * s * s * s
    s = 1.0 - 0.5 * q
    s2 = s * s
    return 21.0 / (16.0 * math.pi) * h3 * s2 * s2 * (2.0 * q + 1.0)


@njit(cache=True, inline="always")
def kernel_dwdr_inv(q, hinv, kernel_id):
    """dW/dr at q with hinv = 1/h. Quadratic: 5/(4πh⁴)(3q/8 − 3/4), design §2.1."""
    h2 = hinv * hinv
    h4 = h2 * h2
    if kernel_id == 0:
        # 3q/8 − 3/4 reaches 0 at q = 2: min(…, 0) is the support cut without a branch.
        return 5.0 / (4.0 * math.pi) * h4 * min(0.375 * q - 0.75, 0.0)
    if kernel_id == 3:
        return h4 / math.pi * min(0.75 * q - 1.5, 0.0)
    if q >= 2.0:
        return 0.0
    if kernel_id == 1:
        if q < 1.0:
            return h4 / math.pi * (-3.0 * q + 2.25 * q * q)
        s = 2.0 - q
        return -h4 / math.pi * 0.75 * s * s
    s = 1.0 - 0.5 * q
    return 21.0 / (16.0 * math.pi) * h4 * (-5.0 * q) * s * s * s


@njit(cache=True)
def kernel_value(q, h, kernel_id):
    """W(q, h) (Johnson's quadratic normalised in 3D, design §2.1; cubic spline; Wendland C2)."""
    return kernel_value_inv(q, 1.0 / h, kernel_id)


@njit(cache=True)
def kernel_dwdr(q, h, kernel_id):
    """dW/dr at q = r/h."""
    return kernel_dwdr_inv(q, 1.0 / h, kernel_id)


# The same kernels normalised in 2D (the r–z plane of sph/axisymmetric.py): σ2/h² in place
# of σ3/h³, σ2 = 2/π (quadratic), 10/(7π) (cubic spline), 7/(4π) (Wendland C2), so that
# ∫W dA = 1 (tests/test_axisymmetric.py integrates them).


@njit(cache=True, inline="always")
def _norm_2d_over_3d(kernel_id):
    """σ2/σ3 of a kernel: its 2D normalisation over the 3D one of kernel_value_inv."""
    if kernel_id == 0:
        return 2.0 / math.pi / (5.0 / (4.0 * math.pi))
    if kernel_id == 1:
        return 10.0 / (7.0 * math.pi) / (1.0 / math.pi)
    return 7.0 / (4.0 * math.pi) / (21.0 / (16.0 * math.pi))


@njit(cache=True, inline="always")
def kernel_value_2d_inv(q, hinv, kernel_id):
    """W(q) normalised in 2D, with hinv = 1/h."""
    return _norm_2d_over_3d(kernel_id) * kernel_value_inv(q, hinv, kernel_id) / hinv


@njit(cache=True, inline="always")
def kernel_dwdr_2d_inv(q, hinv, kernel_id):
    """dW/dr normalised in 2D, with hinv = 1/h."""
    return _norm_2d_over_3d(kernel_id) * kernel_dwdr_inv(q, hinv, kernel_id) / hinv
