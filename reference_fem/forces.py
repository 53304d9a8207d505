"""Nodal forces (design §5): mean-dilatation pressure with bulk viscosity, the physical
viscosity's deviatoric stress, and Flanagan–Belytschko viscous hourglass control.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


@njit(cache=True)
def bulk_viscosity(rho, length, sound_speed, vol_strain_rate, q1, q2):
    """q = ρl(Q1²·l·ε̇v² − Q2·c·ε̇v) in compression (ε̇v < 0), else 0 (LS-DYNA form)."""
    n = rho.shape[0]
    q = np.zeros(n)
    for e in range(n):
        ev = vol_strain_rate[e]
        if ev < 0.0:
            q[e] = rho[e] * length[e] * (q1 * q1 * length[e] * ev * ev - q2 * sound_speed[e] * ev)
    return q


@njit(cache=True, parallel=True)
def hourglass_coefficient(qh, rho, sound_speed, r_c, area):
    """C_hg = QH·ρ·c·2πr_c·√A per element, the Flanagan–Belytschko viscous coefficient
    (the ring's circumference 2πr_c makes the planar form axisymmetric)."""
    n = rho.shape[0]
    out = np.empty(n)
    for e in prange(n):
        out[e] = qh * rho[e] * sound_speed[e] * 2.0 * math.pi * r_c[e] * math.sqrt(area[e])
    return out


@njit(cache=True, parallel=True)
def nodal_forces(x, v, conn, dvdx, total_pressure, b, volume, r_c, rates, viscosity, hg_coef,
                 node_start, node_elements, node_corners):
    """Force on each node (N, 2) and each element's hourglass power (E,), the rate at which
    hourglass control removes kinetic energy.

    f_a = (p + q) ∂V/∂x_a                               (−∫Bᵀσ dV for σ = −(p+q)I)
        − V [s_rr b_a,r + s_rz b_a,z + s_θθ N_a/r_c,  s_rz b_a,r + s_zz b_a,z]
        − C_hg γ_a (Σ_b γ_b v_b)                         (viscous hourglass control)
    with s = 2μ(ε̇ − ⅓ tr ε̇), γ_a = ¼[h_a − (h·r) b_a,r − (h·z) b_a,z], h = (1, −1, 1, −1):
    γ is orthogonal to every linear field, so the control resists only the hourglass mode.
    """
    n_nodes = x.shape[0]
    n_el = conn.shape[0]
    element_force = np.empty((n_el, 4, 2))
    hg_power = np.zeros(n_el)
    for e in prange(n_el):
        P = total_pressure[e]
        err, ezz, erz, ett = rates[e, 0], rates[e, 1], rates[e, 2], rates[e, 3]
        mean = (err + ezz + ett) / 3.0
        two_mu = 2.0 * viscosity
        s_rr = two_mu * (err - mean)
        s_zz = two_mu * (ezz - mean)
        s_tt = two_mu * (ett - mean)
        s_rz = two_mu * erz
        # Hourglass mode h = (1, −1, 1, −1): h_a = 1 − 2(a mod 2).
        h_r = 0.0
        h_z = 0.0
        for a in range(4):
            sign = 1.0 - 2.0 * (a % 2)
            h_r += sign * x[conn[e, a], 0]
            h_z += sign * x[conn[e, a], 1]
        q_r = 0.0
        q_z = 0.0
        for a in range(4):
            g = 0.25 * ((1.0 - 2.0 * (a % 2)) - h_r * b[e, a, 0] - h_z * b[e, a, 1])
            q_r += g * v[conn[e, a], 0]
            q_z += g * v[conn[e, a], 1]
        c_hg = hg_coef[e]
        hoop = s_tt * 0.25 / r_c[e] if r_c[e] > 0.0 else 0.0
        for a in range(4):
            g = 0.25 * ((1.0 - 2.0 * (a % 2)) - h_r * b[e, a, 0] - h_z * b[e, a, 1])
            element_force[e, a, 0] = (P * dvdx[e, a, 0] - volume[e] * (s_rr * b[e, a, 0] + s_rz * b[e, a, 1] + hoop)
                                      - c_hg * g * q_r)
            element_force[e, a, 1] = (P * dvdx[e, a, 1] - volume[e] * (s_rz * b[e, a, 0] + s_zz * b[e, a, 1])
                                      - c_hg * g * q_z)
        hg_power[e] = c_hg * (q_r * q_r + q_z * q_z)
    # Gather each node's share from its elements (no two threads write one node).
    force = np.zeros((n_nodes, 2))
    for n in prange(n_nodes):
        fr = 0.0
        fz = 0.0
        for k in range(node_start[n], node_start[n + 1]):
            fr += element_force[node_elements[k], node_corners[k], 0]
            fz += element_force[node_elements[k], node_corners[k], 1]
        force[n, 0] = fr
        force[n, 1] = fz
    return force, hg_power


def node_element_lists(conn, n_nodes):
    """CSR lists of (element, corner) around each node, in element order (deterministic)."""
    nodes = conn.ravel()
    order = np.argsort(nodes, kind="stable")
    start = np.zeros(n_nodes + 1, dtype=np.int64)
    np.add.at(start, nodes + 1, 1)
    start = np.cumsum(start)
    return start, (order // 4).astype(np.int64), (order % 4).astype(np.int64)
