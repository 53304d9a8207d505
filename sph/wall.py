"""The rigid frictionless wall z = 0 as mirror (ghost) particles (design §4).

Each real particle closer to the wall than 2·h_max gets an image reflected through z = 0
with v_z negated and the same mass, density, energy, h and pressure. For a flat frictionless
wall this is exact: the images make the wall a symmetry plane. The wall only pushes: the rate
kernels drop tensile pressure in pairs with a ghost, so liquid in tension can lift off
(`impact.wall = "bilateral"` keeps it: the images then pull as well as push).
Nothing crosses the wall: as in the FEM (reference_fem/contact.py), a particle that would
cross it in a step is stopped on it (a cavitated particle, p = 0, gets no push from its
image), and the normal kinetic energy this removes is recorded as `energy.contact`.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True)
def mirror_sources(position, reach):
    """Indices of the real particles whose images can touch any real particle (z < reach)."""
    n = position.shape[0]
    k = 0
    for i in range(n):
        if position[i, 2] < reach:
            k += 1
    src = np.empty(k, dtype=np.int64)
    k = 0
    for i in range(n):
        if position[i, 2] < reach:
            src[k] = i
            k += 1
    return src


@njit(cache=True, parallel=True)
def with_ghosts(source, position, velocity, mass, rho, pressure, sound_speed, h):
    """Real particles followed by their mirror images: arrays of length N + len(source)."""
    n = position.shape[0]
    g = source.shape[0]
    x = np.empty((n + g, 3))
    v = np.empty((n + g, 3))
    m = np.empty(n + g)
    r = np.empty(n + g)
    p = np.empty(n + g)
    c = np.empty(n + g)
    hh = np.empty(n + g)
    for i in prange(n):
        for d in range(3):
            x[i, d] = position[i, d]
            v[i, d] = velocity[i, d]
        m[i] = mass[i]
        r[i] = rho[i]
        p[i] = pressure[i]
        c[i] = sound_speed[i]
        hh[i] = h[i]
    for k in range(g):
        i = source[k]
        x[n + k, 0] = position[i, 0]
        x[n + k, 1] = position[i, 1]
        x[n + k, 2] = -position[i, 2]
        v[n + k, 0] = velocity[i, 0]
        v[n + k, 1] = velocity[i, 1]
        v[n + k, 2] = -velocity[i, 2]
        m[n + k] = mass[i]
        r[n + k] = rho[i]
        p[n + k] = pressure[i]
        c[n + k] = sound_speed[i]
        hh[n + k] = h[i]
    return x, v, m, r, p, c, hh


@njit(cache=True, parallel=True)
def mirrored_velocity(source, velocity, out):
    """Refresh the ghosts' velocities (rows N.. of `out`) after a velocity update."""
    n = velocity.shape[0]
    for i in prange(n):
        for d in range(3):
            out[i, d] = velocity[i, d]
    for k in range(source.shape[0]):
        i = source[k]
        out[n + k, 0] = velocity[i, 0]
        out[n + k, 1] = velocity[i, 1]
        out[n + k, 2] = -velocity[i, 2]
    return out


@njit(cache=True, parallel=True)
def unilateral_wall_rate(rate, rate_from_wall, pressure):
    """The wall only pushes (design §4): for a particle in tension (p < 0) the wall images'
    part of a rate is taken out, so the wall neither holds it nor changes its density."""
    out = np.empty_like(rate)
    for i in prange(rate.shape[0]):
        out[i] = rate[i] - rate_from_wall[i] if pressure[i] < 0.0 else rate[i]
    return out


@njit(cache=True)
def stop_at_wall(x, v_half, m, dt):
    """Nothing crosses the wall z = 0 (design §4): a particle whose z would go below 0 in this
    step gets v_z = −z/Δt, so it lands on the wall, and may lift off later. Changes v^{n+1/2}
    in place; returns (kinetic energy removed, Σ m Δv_z): the energy is LS-DYNA's
    sliding-interface energy, ½m(v_z² − v_z'²), the same accounting as the FEM's node stops;
    the momentum is the wall's impulse. A serial loop: the sums are in a fixed order."""
    removed = 0.0
    impulse = 0.0
    for i in range(x.shape[0]):
        if x[i, 2] + dt * v_half[i, 2] < 0.0:
            v_new = -x[i, 2] / dt
            removed += 0.5 * m[i] * (v_half[i, 2] * v_half[i, 2] - v_new * v_new)
            impulse += m[i] * (v_new - v_half[i, 2])
            v_half[i, 2] = v_new
    return removed, impulse


@njit(cache=True, parallel=True)
def drift(x, v_half, dt):
    """x^{n+1} = x^n + Δt v^{n+1/2} (paper eq. 8). A particle `stop_at_wall` landed on the
    wall gets z = 0 exactly: x + Δt(−x/Δt) can round to −1e-22, which is not a crossing."""
    for i in prange(x.shape[0]):
        for d in range(3):
            x[i, d] += dt * v_half[i, d]
        if x[i, 2] < 0.0 and x[i, 2] > -1e-12 * (abs(dt * v_half[i, 2]) + 1e-300):
            x[i, 2] = 0.0
    return x
