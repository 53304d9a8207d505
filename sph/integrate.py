"""Central-difference time stepping with a CFL time step (paper eq. 8, design §4).

    v^{n+1/2} = v^{n−1/2} + ½(Δt^{n+1/2} + Δt^{n−1/2}) a^n
    x^{n+1}   = x^n + Δt^{n+1/2} v^{n+1/2}
Density, energy and h advance with rates evaluated from v^{n+1/2}, centred in the step.
The velocity at the integer time, for records, is v^n = v^{n−1/2} + ½Δt^{n−1/2} a^n.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from impact.eos import gruneisen_linear_form, P_CUT, RHO0


@njit(cache=True, parallel=True)
def cfl_time_step(h, c, mu_max, acc, courant, alpha, beta):
    """Δt = courant · min_I h_I / (c_I + 1.2(α_I c_I + β_I max_J|μ_IJ|)), the Monaghan CFL
    condition with the artificial-viscosity term, and the force condition
    Δt ≤ courant · min_I sqrt(h_I/|a_I|)."""
    dt_cfl = math.inf
    dt_force = math.inf
    # min is exact, so the parallel reduction gives the serial result bit for bit.
    for i in prange(h.shape[0]):
        signal = c[i] + 1.2 * (alpha[i] * c[i] + beta[i] * mu_max[i])
        a = math.sqrt(acc[i, 0] ** 2 + acc[i, 1] ** 2 + acc[i, 2] ** 2)
        dt_cfl = min(dt_cfl, h[i] / signal if signal > 0.0 else math.inf)
        dt_force = min(dt_force, math.sqrt(h[i] / a) if a > 0.0 else math.inf)
    return courant * min(dt_cfl, dt_force)


@njit(cache=True, parallel=True)
def energy_update(e, rho_old, rho_new, p_old, rho_dot, heating, dt, par):
    """e^{n+1} from de/dt = (p/ρ²)ρ̇ + q with p/ρ² averaged over the step (trapezoid).

    The Grüneisen EOS is linear in E = ρ0·e (p = A(ρ) + B(ρ)E), so the implicit average
    has a closed form, particle by particle; this keeps the energy balance second order in
    Δt (the same device as the FEM's energy update, design §5). `rho_dot` is the ρ̇ the
    density advances with, so pressure work and compression match exactly.
    """
    rho0 = par[RHO0]
    out = np.empty_like(e)
    for i in prange(e.shape[0]):
        d = dt * rho_dot[i]
        r2 = rho_new[i] * rho_new[i]
        e_star = e[i] + dt * heating[i] + 0.5 * p_old[i] / (rho_old[i] * rho_old[i]) * d
        a, b = gruneisen_linear_form(rho_new[i], par)
        e_new = (e_star + 0.5 * d * a / r2) / (1.0 - 0.5 * d * b * rho0 / r2)
        if a + b * rho0 * e_new < par[P_CUT]:
            e_new = e_star + 0.5 * d * par[P_CUT] / r2
        out[i] = e_new
    return out


@njit(cache=True, parallel=True)
def kicked(v, acc, dt, out):
    """out = v + Δt·a, row by row (the velocity updates of the module docstring, with Δt the
    half or the whole step; `out` may be `v`)."""
    for i in prange(v.shape[0]):
        for d in range(3):
            out[i, d] = v[i, d] + dt * acc[i, d]
    return out


@njit(cache=True)
def kinetic_and_internal_energy(m, v, e):
    """Σ ½ m|v|² and Σ m e over the particles (the energy columns of the history)."""
    kinetic = 0.0
    internal = 0.0
    for i in range(m.shape[0]):
        kinetic += 0.5 * m[i] * (v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1] + v[i, 2] * v[i, 2])
        internal += m[i] * e[i]
    return kinetic, internal
