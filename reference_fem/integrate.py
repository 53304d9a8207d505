"""The FEM's per-step arithmetic outside the element operators, compiled (design §5): the
stable time step, the constrained acceleration, the energy update and the energy sums.

Each is one pass over nodes or elements, so a step makes no large temporaries; the
element-wise formulas are evaluated in the same order as their NumPy forms, so the motion
is the same to the bit.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from impact.eos import gruneisen_linear_form, P_CUT


@njit(cache=True, inline="always")
def _transit_time(length, c, vol_rate, q1, q2):
    """l/(Q + √(Q² + c²)), Q = Q2·c + Q1²·l·|min(ε̇v, 0)|: one element's transit time with
    bulk viscosity (design §5); inf when it carries no signal."""
    signal = q2 * c + q1 * q1 * length * abs(min(vol_rate, 0.0))
    speed = signal + math.sqrt(signal * signal + c * c)
    return length / speed if speed > 0.0 else math.inf


@njit(cache=True, parallel=True)
def stable_time_step(length, c, vol_rate, q1, q2):
    """min_e of `_transit_time`: the stable Δt before the Courant factor."""
    dt = math.inf
    for e in prange(length.shape[0]):   # min is exact: parallel equals serial
        dt = min(dt, _transit_time(length[e], c[e], vol_rate[e], q1, q2))
    return dt


@njit(cache=True, parallel=True)
def element_transit_times(length, c, vol_rate, q1, q2):
    """Each element's `_transit_time` (E,): what ALE erosion compares."""
    out = np.empty(length.shape[0])
    for e in prange(length.shape[0]):
        out[e] = _transit_time(length[e], c[e], vol_rate[e], q1, q2)
    return out


@njit(cache=True, parallel=True)
def constrained_acceleration(force, mass, x, on_axis, radial_fixed, wall_pulls):
    """a = f/M with the constraints applied to it: a_r = 0 on the axis (or everywhere in the
    uniaxial mode), and a node resting on the wall (z ≤ 0) is not pulled into it (nor, with
    `wall_pulls`, away from it). Returns
    (a, which nodes the wall holds); Σ −M a_z over those is the wall's resting reaction."""
    n = mass.shape[0]
    acc = np.empty((n, 2))
    held = np.zeros(n, dtype=np.bool_)
    for i in prange(n):
        acc[i, 0] = 0.0 if (on_axis[i] or radial_fixed) else force[i, 0] / mass[i]
        az = force[i, 1] / mass[i]
        if x[i, 1] <= 0.0 and (az < 0.0 or wall_pulls):
            held[i] = True
            az = 0.0
        acc[i, 1] = az
    return acc, held


@njit(cache=True)
def resting_reaction(force, mass, held):
    """The wall's push on the nodes it holds: −Σ M a_z of their free acceleration."""
    total = 0.0
    for i in range(mass.shape[0]):
        if held[i]:
            total -= mass[i] * (force[i, 1] / mass[i])
    return total


@njit(cache=True)
def kinetic_energy(mass, v):
    """½ Σ M |v|² over the nodes (lumped mass)."""
    total = 0.0
    for i in range(mass.shape[0]):
        total += mass[i] * (v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1])
    return 0.5 * total


@njit(cache=True)
def kinetic_energy_removed(mass, v_free, v_constrained):
    """½ Σ M (|v_free|² − |v_constrained|²), node by node: what the constraints took away."""
    total = 0.0
    for i in range(mass.shape[0]):
        total += mass[i] * ((v_free[i, 0] * v_free[i, 0] - v_constrained[i, 0] * v_constrained[i, 0])
                            + (v_free[i, 1] * v_free[i, 1] - v_constrained[i, 1] * v_constrained[i, 1]))
    return 0.5 * total


@njit(cache=True)
def weighted_sum(values, weights):
    """Σ values·weights (e.g. the internal energy Σ E·V0, the wall's Σ M Δv)."""
    total = 0.0
    for i in range(values.shape[0]):
        total += values[i] * weights[i]
    return total


@njit(cache=True, parallel=True)
def viscous_work(rates, volume, viscosity, dt):
    """Δt·V·2μ(ε̇:ε̇ − (tr ε̇)²/3) per element, the physical viscosity's dissipation; rates
    are (ε̇rr, ε̇zz, ε̇rz, ε̇θθ)."""
    n = volume.shape[0]
    out = np.empty(n)
    for e in prange(n):
        err, ezz, erz, ett = rates[e, 0], rates[e, 1], rates[e, 2], rates[e, 3]
        trace = err + ezz + ett
        out[e] = dt * volume[e] * (2 * viscosity) * (err * err + ezz * ezz + ett * ett + 2 * (erz * erz)
                                                    - trace * trace / 3.0)
    return out


@njit(cache=True, parallel=True)
def energy_update(E, V0, volume_old, volume_new, p_old, q, rho_new, viscous_work, par):
    """E^{n+1} (per initial volume) from dU = −(½(p^n + p^{n+1}) + q) dV + W_visc, U = E·V0;
    p^{n+1} = A(ρ) + B(ρ)E^{n+1} makes the trapezoid rule explicit (design §5)."""
    out = np.empty_like(E)
    for e in prange(E.shape[0]):
        dV = volume_new[e] - volume_old[e]
        a, b = gruneisen_linear_form(rho_new[e], par)
        u_star = E[e] * V0[e] - (0.5 * p_old[e] + q[e]) * dV + viscous_work[e]
        E_new = (u_star - 0.5 * a * dV) / (V0[e] + 0.5 * b * dV)
        if a + b * E_new < par[P_CUT]:
            E_new = (u_star - 0.5 * par[P_CUT] * dV) / V0[e]
        out[e] = E_new
    return out


@njit(cache=True, parallel=True)
def count_unsound(x, v, E, rho, p):
    """How many nodes or elements are non-finite, below the wall, or of density ≤ 0
    (one pass; 0 nearly always, and then no diagnosis is built)."""
    bad = 0
    for i in prange(x.shape[0]):
        if not (np.isfinite(x[i, 0]) and np.isfinite(x[i, 1]) and np.isfinite(v[i, 0]) and np.isfinite(v[i, 1])
                and x[i, 1] >= -1e-9):
            bad += 1
    for e in prange(E.shape[0]):
        if not (np.isfinite(E[e]) and np.isfinite(p[e]) and np.isfinite(rho[e]) and rho[e] > 0.0):
            bad += 1
    return bad
