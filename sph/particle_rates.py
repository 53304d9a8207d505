"""The per-particle rates of the SPH step (design §2.3, §4): h's rate from the density's, the
Morris–Monaghan viscosity switch and Balsara's shear limiter. Each reads a particle's own
fields and the pair kernels' sums (sph/rates.py), never a pair."""
from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True, parallel=True)
def smoothing_length_rate(h, rho, rho_dot, dimension=3.0):
    """ḣ = (h/d)∇·v = −h ρ̇/(dρ) (design §2.3), so h ∝ ρ^(−1/3) with d = 3; d = 1 is the
    paper's eq. (13) as printed (sph.formulation = "paper_as_printed")."""
    n = rho_dot.shape[0]
    out = np.empty(n)
    for i in prange(n):
        out[i] = -h[i] * rho_dot[i] / (dimension * rho[i])
    return out


@njit(cache=True)
def viscosity_switch_rate(alpha, alpha_min, alpha_max, decay, h, c, rho, rho_dot):
    """Morris & Monaghan (1997) time-dependent α:
    α̇ = −(α − α_min)·decay·c/h + max(−∇·v, 0)(α_max − α), with ∇·v = −ρ̇/ρ.
    The AV stays where the flow is compressed and dies away in a shear or spreading flow,
    where α = 1 would act as a viscosity ν ≈ αhc/10 far above the liquid's."""
    n = alpha.shape[0]
    out = np.empty(n)
    for i in range(n):
        compression = max(rho_dot[i] / rho[i], 0.0)
        out[i] = -(alpha[i] - alpha_min) * decay * c[i] / h[i] + compression * (alpha_max - alpha[i])
    return out


@njit(cache=True, parallel=True)
def balsara_factor(rho, rho_dot, curl, c, h):
    """Balsara's (1995) shear limiter f_I = |∇·v| / (|∇·v| + |∇×v| + 1e-4 c/h), with
    ∇·v = −ρ̇/ρ: near 1 in a compression (the shock at the wall), near 0 in a shear flow,
    where a constant α would act as a viscosity ν ≈ αhc/10. It multiplies α and β."""
    n = rho.shape[0]
    out = np.empty(n)
    for i in prange(n):
        div = abs(rho_dot[i] / rho[i])
        denominator = div + curl[i] + 1e-4 * c[i] / h[i]
        # At rest in a cavitated state (c = 0) the limiter has nothing to tell: f = 1, α as set.
        out[i] = div / denominator if denominator > 0.0 else 1.0
    return out
