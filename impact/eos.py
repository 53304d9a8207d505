"""Mie–Grüneisen equation of state, LS-DYNA *EOS_GRUNEISEN form (design §1, §2 item 4).

E is internal energy per unit *initial* volume, E = ρ0·e (e per unit mass).
Compression (μ = ρ/ρ0 − 1 > 0), paper eq. (14) with the squared denominator:
    p = ρ0C²μ[1 + (1 − γ0/2)μ − (a/2)μ²] / [1 − (S1−1)μ − S2 μ²/(μ+1) − S3 μ³/(μ+1)²]²
        + (γ0 + aμ)E
Expansion (μ ≤ 0), paper eq. (15):
    p = ρ0C²μ + (γ0 + aμ)E

The functions are Numba-compiled scalar functions taking the parameter array built by
`eos_parameters`, so SPH kernels and the FEM loop call the same code.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

# Index of each parameter in the array passed to the kernels.
RHO0, C0, S1, S2, S3, GAMMA0, A_COEF, P_CUT = range(8)


def eos_parameters(rho0, C, S1, S2, S3, gamma0, a, pressure_cutoff=-np.inf) -> np.ndarray:
    """Pack the EOS constants (internal units) in the order the kernels read them."""
    return np.array([rho0, C, S1, S2, S3, gamma0, a, pressure_cutoff], dtype=np.float64)


@njit(cache=True, inline="always")
def _compression_terms(mu, par):
    """f(μ), f'(μ), D(μ), D'(μ) of the compression branch."""
    rho0c2 = par[RHO0] * par[C0] * par[C0]
    g0, a = par[GAMMA0], par[A_COEF]
    s1, s2, s3 = par[S1], par[S2], par[S3]
    f = rho0c2 * mu * (1.0 + (1.0 - 0.5 * g0) * mu - 0.5 * a * mu * mu)
    df = rho0c2 * (1.0 + 2.0 * (1.0 - 0.5 * g0) * mu - 1.5 * a * mu * mu)
    m1 = mu + 1.0
    d = 1.0 - (s1 - 1.0) * mu - s2 * mu * mu / m1 - s3 * mu ** 3 / (m1 * m1)
    dd = -(s1 - 1.0) - s2 * (mu * mu + 2.0 * mu) / (m1 * m1) - s3 * (mu ** 3 + 3.0 * mu * mu) / m1 ** 3
    return f, df, d, dd


@njit(cache=True)
def gruneisen_linear_form(rho, par):
    """(A, B) with p(ρ, E) = A(ρ) + B(ρ)·E before the cutoff: the EOS is linear in E, which
    gives both solvers a closed-form energy update."""
    mu = rho / par[RHO0] - 1.0
    if mu > 0.0:
        f, _, d, _ = _compression_terms(mu, par)
        return f / (d * d), par[GAMMA0] + par[A_COEF] * mu
    return par[RHO0] * par[C0] * par[C0] * mu, par[GAMMA0] + par[A_COEF] * mu


@njit(cache=True)
def gruneisen_pressure(rho, E, par):
    """Pressure p(ρ, E) [Mbar], E per unit initial volume (eq. 14/15, design §2.4).

    The optional tensile cutoff (material.pressure_cutoff) bounds p from below.
    """
    cold, gruneisen = gruneisen_linear_form(rho, par)
    return max(cold + gruneisen * E, par[P_CUT])


@njit(cache=True)
def gruneisen_sound_speed(rho, E, par):
    """Isentropic sound speed c = sqrt(∂p/∂ρ|_s) [cm/µs].

    c² = (1/ρ0) ∂p/∂μ|_E + (p/ρ²) ∂p/∂e|_ρ with ∂p/∂e = ρ0(γ0 + aμ), because de = p/ρ² dρ
    along an isentrope. Clamped at zero from below (a state with c² < 0 is unphysical; the
    solvers' blow-up checks catch it through ρ and p).
    """
    rho0 = par[RHO0]
    mu = rho / rho0 - 1.0
    gruneisen = par[GAMMA0] + par[A_COEF] * mu
    if mu > 0.0:
        f, df, d, dd = _compression_terms(mu, par)
        p = f / (d * d) + gruneisen * E
        dp_dmu = df / (d * d) - 2.0 * f * dd / (d * d * d) + par[A_COEF] * E
    else:
        p = rho0 * par[C0] * par[C0] * mu + gruneisen * E
        dp_dmu = rho0 * par[C0] * par[C0] + par[A_COEF] * E
    c2 = dp_dmu / rho0 + p / (rho * rho) * rho0 * gruneisen
    return math.sqrt(max(c2, 0.0))


@njit(cache=True, parallel=True)
def pressure_and_sound_speed(rho, e, par, p_out, c_out):
    """Vectorised EOS over particles/elements: e is specific internal energy (per mass)."""
    rho0 = par[RHO0]
    for i in prange(rho.shape[0]):
        E = rho0 * e[i]
        p_out[i] = gruneisen_pressure(rho[i], E, par)
        c_out[i] = gruneisen_sound_speed(rho[i], E, par)
    return p_out, c_out


def hugoniot_state(rho0, C, S1, u):
    """Rankine–Hugoniot state of a linear Us–up material shocked to particle speed u.

    Returns (Us, rho, E, p) with E = ½ρ0u² per initial volume and p = ρ0·Us·u.
    """
    Us = C + S1 * u
    rho = rho0 * Us / (Us - u)
    return Us, rho, 0.5 * rho0 * u * u, rho0 * Us * u
