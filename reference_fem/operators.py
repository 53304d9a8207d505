"""Element geometry and kinematics on the current configuration (design §5), Numba.

For a Q1 quadrilateral with straight edges (nodes a = 0..3 counter-clockwise in r–z):
- volume by Pappus, V = 2π∫r dA = (π/3) Σ_i (r_i + r_{i+1})(r_i z_{i+1} − r_{i+1} z_i), and
  its exact gradient ∂V/∂x_a — the volume-weighted Galerkin force of a constant pressure,
  2π∫(N_a,r + N_a/r) r dA, equals ∂V/∂r_a (and 2π∫N_a,z r dA = ∂V/∂z_a);
- the uniform-gradient (Flanagan–Belytschko) derivatives b_a = ∂N_a/∂x at the centroid;
- corner Jacobians, whose sign says whether the element is still valid.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


@njit(cache=True, parallel=True)
def element_geometry(x, conn):
    """Per element: volume V, ∂V/∂x_a (E,4,2), b_a (E,4,2), area A, centroid radius r_c
    (mean of the nodes), time-step length l, and the smallest corner Jacobian."""
    n_el = conn.shape[0]
    volume = np.empty(n_el)
    dvdx = np.empty((n_el, 4, 2))
    b = np.empty((n_el, 4, 2))
    area = np.empty(n_el)
    r_c = np.empty(n_el)
    length = np.empty(n_el)
    min_jac = np.empty(n_el)
    for e in prange(n_el):
        # Corner coordinates as tuples, not arrays: no allocation per element.
        n0, n1, n2, n3 = conn[e, 0], conn[e, 1], conn[e, 2], conn[e, 3]
        r = (x[n0, 0], x[n1, 0], x[n2, 0], x[n3, 0])
        z = (x[n0, 1], x[n1, 1], x[n2, 1], x[n3, 1])
        vol = 0.0
        ar = 0.0
        for i in range(4):
            j = (i + 1) % 4
            cross = r[i] * z[j] - r[j] * z[i]
            vol += (r[i] + r[j]) * cross
            ar += cross
        volume[e] = math.pi / 3.0 * vol
        ar *= 0.5
        area[e] = ar
        for a in range(4):
            nxt = (a + 1) % 4
            prv = (a + 3) % 4
            c_a = r[a] * z[nxt] - r[nxt] * z[a]
            c_p = r[prv] * z[a] - r[a] * z[prv]
            s_a = r[a] + r[nxt]
            s_p = r[prv] + r[a]
            dvdx[e, a, 0] = math.pi / 3.0 * (c_a + s_a * z[nxt] + c_p - s_p * z[prv])
            dvdx[e, a, 1] = math.pi / 3.0 * (-s_a * r[nxt] + s_p * r[prv])
        inv = 1.0 / (2.0 * ar)
        b[e, 0, 0] = (z[1] - z[3]) * inv
        b[e, 1, 0] = (z[2] - z[0]) * inv
        b[e, 2, 0] = (z[3] - z[1]) * inv
        b[e, 3, 0] = (z[0] - z[2]) * inv
        b[e, 0, 1] = (r[3] - r[1]) * inv
        b[e, 1, 1] = (r[0] - r[2]) * inv
        b[e, 2, 1] = (r[1] - r[3]) * inv
        b[e, 3, 1] = (r[2] - r[0]) * inv
        r_c[e] = 0.25 * (r[0] + r[1] + r[2] + r[3])
        # The longest side, as the largest of the four math.hypot, but calling it only for
        # the sides whose squared length is within 1e-12 of the largest: any other is shorter
        # by far more than the few ulp by which hypot and the squares can be off, so the value
        # is the same to the bit, at one or two hypot calls instead of four. (sqrt of the
        # largest square would be cheaper still, but differs from hypot in the last bit, and
        # the ALE runs amplify that: p8.ur at 90 us moved by 15 % on the paper mesh.)
        dr0, dz0 = r[1] - r[0], z[1] - z[0]
        dr1, dz1 = r[2] - r[1], z[2] - z[1]
        dr2, dz2 = r[3] - r[2], z[3] - z[2]
        dr3, dz3 = r[0] - r[3], z[0] - z[3]
        side2 = (dr0 * dr0 + dz0 * dz0, dr1 * dr1 + dz1 * dz1, dr2 * dr2 + dz2 * dz2, dr3 * dr3 + dz3 * dz3)
        total = side2[0] + side2[1] + side2[2] + side2[3]
        cut = max(max(side2[0], side2[1]), max(side2[2], side2[3])) * (1.0 - 1e-12)
        longest = 0.0
        for a in range(4):
            # (A NaN coordinate makes the total NaN: then every side, as before.)
            if total != total or not side2[a] < cut:
                longest = max(longest, math.hypot(r[(a + 1) % 4] - r[a], z[(a + 1) % 4] - z[a]))
        # A/longest side (LS-DYNA's shell length): the side of a square, and the thickness of
        # a flattened a×b element (√2·A/max diagonal gave √2·b there: a step 1.4× too long
        # for the through-thickness mode of a thin element that the wall does not hold).
        length[e] = ar / longest
        jmin = math.inf
        for a in range(4):
            nxt = (a + 1) % 4
            prv = (a + 3) % 4
            jac = (r[nxt] - r[a]) * (z[prv] - z[a]) - (z[nxt] - z[a]) * (r[prv] - r[a])
            jmin = min(jmin, jac)
        min_jac[e] = jmin
    return volume, dvdx, b, area, r_c, length, min_jac


@njit(cache=True, parallel=True)
def strain_rates(v, conn, b, r_c):
    """Centroid rates of deformation (E, 4): ε̇rr, ε̇zz, ε̇rz, ε̇θθ = v_r/r (design §5).
    With uniform-gradient b they are exact for any linear velocity field."""
    n_el = conn.shape[0]
    out = np.empty((n_el, 4))
    for e in prange(n_el):
        err = 0.0
        ezz = 0.0
        erz = 0.0
        vr_mean = 0.0
        for a in range(4):
            n = conn[e, a]
            err += v[n, 0] * b[e, a, 0]
            ezz += v[n, 1] * b[e, a, 1]
            erz += 0.5 * (v[n, 0] * b[e, a, 1] + v[n, 1] * b[e, a, 0])
            vr_mean += 0.25 * v[n, 0]
        out[e, 0] = err
        out[e, 1] = ezz
        out[e, 2] = erz
        out[e, 3] = vr_mean / r_c[e] if r_c[e] > 0.0 else 0.0
    return out


@njit(cache=True, parallel=True)
def volume_rate(v, conn, dvdx):
    """V̇_e = Σ_a ∂V/∂x_a · v_a (exact for the Pappus volume)."""
    n_el = conn.shape[0]
    out = np.empty(n_el)
    for e in prange(n_el):
        acc = 0.0
        for a in range(4):
            n = conn[e, a]
            acc += dvdx[e, a, 0] * v[n, 0] + dvdx[e, a, 1] * v[n, 1]
        out[e] = acc
    return out
