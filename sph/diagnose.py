"""Diagnosing a numerically unsound SPH state (design §10): the first bad particle and what
is wrong with it, so a blow-up stops with words, not a traceback."""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


def largest_energy_particle(x, v, rho, e, h, particle_id):
    """The energy check's culprit: the particle of largest specific energy, as words."""
    specific = 0.5 * (v * v).sum(axis=1) + e
    i = int(np.nanargmax(np.where(np.isfinite(specific), specific, np.inf)))
    return (f"largest specific energy at particle {particle_id[i]}: x = {x[i].tolist()}, v = {v[i].tolist()}, "
            f"rho = {rho[i]:.6g}, e = {e[i]:.6g}, h = {h[i]:.6g}")


BAD_STATES = ("non-finite state", "density <= 0", "h outside [0.1, 10] x", "particle below the wall z = 0")


@njit(cache=True, parallel=True)
def count_bad_particles(x, v, rho, e, h, h_ref):
    """How many particles fail any check of BAD_STATES (one parallel pass; 0 nearly always).
    `h_ref` is each particle's reference smoothing length (diagnose)."""
    bad = 0
    for i in prange(rho.shape[0]):
        sound = (np.isfinite(rho[i]) and np.isfinite(e[i]) and np.isfinite(x[i, 0]) and np.isfinite(x[i, 1])
                 and np.isfinite(x[i, 2]) and np.isfinite(v[i, 0]) and np.isfinite(v[i, 1])
                 and np.isfinite(v[i, 2]) and rho[i] > 0.0 and h[i] >= 0.1 * h_ref[i] and h[i] <= 10.0 * h_ref[i]
                 and x[i, 2] >= 0.0)
        if not sound:
            bad += 1
    return bad


@njit(cache=True)
def first_bad_particle(x, v, rho, e, h, h_ref):
    """(check, particle) of the first failed check in BAD_STATES order, or (-1, -1)."""
    n = rho.shape[0]
    for check in range(4):
        for i in range(n):
            if check == 0:
                bad = not (np.isfinite(rho[i]) and np.isfinite(e[i]) and np.isfinite(x[i, 0]) and np.isfinite(x[i, 1])
                           and np.isfinite(x[i, 2]) and np.isfinite(v[i, 0]) and np.isfinite(v[i, 1]) and np.isfinite(v[i, 2]))
            elif check == 1:
                bad = rho[i] <= 0.0
            elif check == 2:
                bad = h[i] < 0.1 * h_ref[i] or h[i] > 10.0 * h_ref[i]
            else:
                bad = x[i, 2] < 0.0
            if bad:
                return check, i
    return -1, -1


def diagnose(x, v, rho, e, h, h_ref, t, particle_id, h_ref_name="h0"):
    """First particle in a non-physical state, as a sentence; None if all are sound.

    `h_ref`: the smoothing length each particle has at the initial density (a number: h0 in
    3D, where h/h0 = (ρ0/ρ)^(1/3); an array in r–z, ring_reference_h), so the h bound is a
    bound on the density a kernel still resolves, whatever the geometry."""
    h_ref = np.broadcast_to(np.asarray(h_ref, dtype=np.float64), rho.shape)
    if count_bad_particles(x, v, rho, e, h, h_ref) == 0:
        return None
    check, i = first_bad_particle(x, v, rho, e, h, h_ref)
    what = BAD_STATES[check] + (f" {h_ref_name} = {h_ref[i]:.4g} cm" if check == 2 else "")
    return (f"{what} at t = {t:.6g} us: particle {particle_id[i]} at x = {x[i].tolist()}, v = {v[i].tolist()}, "
            f"rho = {rho[i]:.6g}, e = {e[i]:.6g}, h = {h[i]:.6g}")


@njit(cache=True, parallel=True)
def ring_reference_h(h0, ring_radius0, particle_id, ring_radius):
    """h0·√(r̃0/r̃): the smoothing length of an r–z ring at its present mean radius r̃ and the
    initial density (design §4.8), with r̃0 = ring_radius0[particle_id] (layout order). h ∝ √A
    and A = m/(2πρr̃), so a ring that moves out from r̃0 to r̃ at constant density has its
    section, and its h, shrink by √(r̃0/r̃): kinematics, not a blow-up. h/h_ref = √(ρ0/ρ)
    then, and [0.1, 10] of it bounds ρ to [0.01, 100] ρ0."""
    out = np.empty(particle_id.shape[0])
    for i in prange(particle_id.shape[0]):
        out[i] = h0 * math.sqrt(ring_radius0[particle_id[i]] / ring_radius[i])
    return out


def step_setter(h, c, mu_max, acc, alpha, beta, x, particle_id):
    """The particle whose CFL or force condition (sph.integrate.cfl_time_step) sets the step,
    as words: the time-step collapse check's culprit."""
    signal = c + 1.2 * (alpha * c + beta * mu_max)
    a = np.sqrt((acc * acc).sum(axis=1))
    with np.errstate(divide="ignore", invalid="ignore"):
        dt_cfl = np.where(signal > 0, h / signal, np.inf)
        dt_force = np.where(a > 0, np.sqrt(h / np.where(a > 0, a, 1.0)), np.inf)
    per = np.minimum(dt_cfl, dt_force)
    i = int(np.nanargmin(np.where(np.isnan(per), -np.inf, per)))
    which = "CFL (h / signal speed)" if dt_cfl[i] <= dt_force[i] else "force (sqrt(h/|a|))"
    return (f"the step is set by particle {particle_id[i]} ({which} condition): x = {x[i].tolist()}, h = {h[i]:.6g}, "
            f"c = {c[i]:.6g}, max |mu| = {mu_max[i]:.6g}, |a| = {a[i]:.6g}")
