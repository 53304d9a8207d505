"""Diagnosing a numerically unsound SPH state (design §10): the first bad particle and what
is wrong with it, so a blow-up stops with words, not a traceback."""
from __future__ import annotations

import numpy as np
from numba import njit, prange


def largest_energy_particle(x, v, rho, e, h, particle_id):
    """The energy check's culprit: the particle of largest specific energy, as words."""
    specific = 0.5 * (v * v).sum(axis=1) + e
    i = int(np.nanargmax(np.where(np.isfinite(specific), specific, np.inf)))
    return (f"largest specific energy at particle {particle_id[i]}: x = {x[i].tolist()}, v = {v[i].tolist()}, "
            f"rho = {rho[i]:.6g}, e = {e[i]:.6g}, h = {h[i]:.6g}")


BAD_STATES = ("non-finite state", "density <= 0", "h outside [0.1, 10] x h0", "particle below the wall z = 0")


@njit(cache=True, parallel=True)
def count_bad_particles(x, v, rho, e, h, h0):
    """How many particles fail any check of BAD_STATES (one parallel pass; 0 nearly always)."""
    bad = 0
    for i in prange(rho.shape[0]):
        sound = (np.isfinite(rho[i]) and np.isfinite(e[i]) and np.isfinite(x[i, 0]) and np.isfinite(x[i, 1])
                 and np.isfinite(x[i, 2]) and np.isfinite(v[i, 0]) and np.isfinite(v[i, 1])
                 and np.isfinite(v[i, 2]) and rho[i] > 0.0 and h[i] >= 0.1 * h0 and h[i] <= 10.0 * h0
                 and x[i, 2] >= 0.0)
        if not sound:
            bad += 1
    return bad


@njit(cache=True)
def first_bad_particle(x, v, rho, e, h, h0):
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
                bad = h[i] < 0.1 * h0 or h[i] > 10.0 * h0
            else:
                bad = x[i, 2] < 0.0
            if bad:
                return check, i
    return -1, -1


def diagnose(x, v, rho, e, h, h0, t, particle_id):
    """First particle in a non-physical state, as a sentence; None if all are sound."""
    if count_bad_particles(x, v, rho, e, h, h0) == 0:
        return None
    check, i = first_bad_particle(x, v, rho, e, h, h0)
    what = BAD_STATES[check] + (f" = {h0:.4g} cm" if check == 2 else "")
    return (f"{what} at t = {t:.6g} us: particle {particle_id[i]} at x = {x[i].tolist()}, v = {v[i].tolist()}, "
            f"rho = {rho[i]:.6g}, e = {e[i]:.6g}, h = {h[i]:.6g}")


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
