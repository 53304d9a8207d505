"""Mass-weighted integrals of the spreading flow that converge where a point does not
(design §6, "Curves"), computed the same way by both solvers from their material points
(SPH particles or rings, FEM nodes with their lumped masses) for every history row:

- `outer.mass`, `outer.momentum_r`: the mass beyond the cylinder r = OUTER_RADIUS_FACTOR·R
  and its radial momentum Σ m v_r. Mass is conserved, so the change of `outer.mass` over a
  window is the mass that crossed the cylinder (the time-mean mass flux); the change of
  `outer.momentum_r` is the radial momentum delivered through it and by the forces on the
  material outside it. The edge particle (p63, at the 90° contact corner) has a slip speed
  that grows without bound with resolution (the corner's pressure-impulse singularity), but
  these integrals over the sheet do not.
- `shape.front_radius`: r_f, the smallest radius within which FRONT_MASS_FRACTION of the mass
  lies (the mass-weighted quantile of r), the front of the sheet without its last fragments,
  which `shape.radius` (the largest r of any particle or node) follows.

The late flow's measures (design §6, "The late flow"): after the impact phase the flow is a round
jet impinging on the wall, with a thin sheet spreading along it.
- `mass.r_mean`, `mass.z_cm`: the mass-weighted mean radius and the centre of mass's height.
- `outer.mass_<k>R` for k in FLUX_RADII: the mass beyond r = kR. Mass is conserved, so its change
  over a window divided by the window's length is the mean radial mass flux through that
  cylinder, with no band to choose.
- `sheet.thickness_<k>R` for k in SHEET_RADII: the mass in the annulus kR ± SHEET_BAND·R over
  ρ0 times the annulus' area, the thickness of a sheet of density ρ0 (p ≈ 0 there, so ρ ≈ ρ0).
  For a sheet of h(r) = R²/(2r), the mass conservation's profile, this is exact whatever the
  band: the mass per unit radius of that sheet is constant, ρ0·πR².
- `sheet.speed_<k>R` for k = SHEET_FROM: the mass-weighted mean speed |v| of the material in the
  annulus kR ± SHEET_BAND·R, where the thickness is measured; by Bernoulli along the free surface
  (p = 0) the sheet moves at u0 there once it is fed by the quasi-steady jet. It is 0 while no
  material lies there, every cell being finite.
"""
from __future__ import annotations

import numpy as np
from numba import njit

OUTER_RADIUS_FACTOR = 1.2      # the cylinder r = 1.2 R: outside the body at t = 0, inside the sheet by 3 µs
FRONT_MASS_FRACTION = 0.99     # r_f holds 99 % of the mass
_BINS = 1024                   # histogram bins for the quantile's first pass (the second is exact)
FLUX_RADII = (1.0, 2.0, 3.0)   # outer.mass_<k>R
SHEET_RADII = (2.0, 3.0, 4.0)  # sheet.thickness_<k>R: the sheet is thinner than R/4 beyond 2R
SHEET_BAND = 0.25              # the annulus kR ± 0.25 R: at least 2 spacings of the paper's layout (0.03 cm)
SHEET_FROM = 2.0               # sheet.speed_2R: the annulus at 2R, past the turning flow near the axis


def _factor_name(k: float) -> str:
    return f"{k:g}R"


# The columns late_flow_integrals adds, in its order (impact/contract.py: HISTORY_COLUMNS).
LATE_FLOW_COLUMNS = ("mass.r_mean", "mass.z_cm", *(f"outer.mass_{_factor_name(k)}" for k in FLUX_RADII),
                     *(f"sheet.thickness_{_factor_name(k)}" for k in SHEET_RADII),
                     f"sheet.speed_{_factor_name(SHEET_FROM)}")


@njit(cache=True)
def radial_integrals(r, v_r, m, r_outer, fraction):
    """(mass beyond r_outer, Σ m v_r beyond it, r_f): r_f is the smallest r_k such that the
    points with r ≤ r_k hold at least `fraction` of the mass. O(n): a mass histogram finds the
    bin where the cumulative mass crosses the target, and only that bin's points are sorted."""
    n = r.shape[0]
    total, m_out, p_out, r_max = 0.0, 0.0, 0.0, 0.0
    for i in range(n):
        total += m[i]
        if r[i] > r_outer:
            m_out += m[i]
            p_out += m[i] * v_r[i]
        if r[i] > r_max:
            r_max = r[i]
    if r_max <= 0.0:
        return m_out, p_out, 0.0
    hist = np.zeros(_BINS)
    scale = _BINS / r_max
    for i in range(n):
        k = min(int(r[i] * scale), _BINS - 1)
        hist[k] += m[i]
    target = fraction * total
    below = 0.0
    k = 0
    while k < _BINS - 1 and below + hist[k] < target:
        below += hist[k]
        k += 1
    count = 0
    for i in range(n):
        if min(int(r[i] * scale), _BINS - 1) == k:
            count += 1
    rs = np.empty(count)
    ms = np.empty(count)
    j = 0
    for i in range(n):
        if min(int(r[i] * scale), _BINS - 1) == k:
            rs[j] = r[i]
            ms[j] = m[i]
            j += 1
    order = np.argsort(rs, kind="mergesort")
    for j in range(count):
        below += ms[order[j]]
        if below >= target:
            return m_out, p_out, rs[order[j]]
    # Round-off between the two passes' sums: the crossing is this bin's last point.
    return m_out, p_out, rs[order[count - 1]]


def late_flow_integrals(r, z, v_r, v_z, m, radius, density) -> dict:
    """The late flow's columns of the module docstring (LATE_FLOW_COLUMNS) from the points'
    (r, z), (v_r, v_z) and masses, for a body of initial radius `radius` (cm) and density ρ0."""
    total = float(m.sum())
    row = {"mass.r_mean": float((m * r).sum()) / total, "mass.z_cm": float((m * z).sum()) / total}
    for k in FLUX_RADII:
        row[f"outer.mass_{_factor_name(k)}"] = float(m[r > k * radius].sum())
    band = SHEET_BAND * radius
    for k in SHEET_RADII:
        inner, outer = k * radius - band, k * radius + band
        in_band = (r >= inner) & (r < outer)
        row[f"sheet.thickness_{_factor_name(k)}"] = float(m[in_band].sum()) / (density * np.pi * (outer ** 2 - inner ** 2))
    in_band = (r >= SHEET_FROM * radius - band) & (r < SHEET_FROM * radius + band)
    m_band = float(m[in_band].sum())
    # No material there yet (before the sheet arrives): 0, as the record contract wants every cell
    # finite; sheet.thickness_2R = 0 on the same row says there is no sheet to have a speed.
    row[f"sheet.speed_{_factor_name(SHEET_FROM)}"] = (float((m[in_band] * np.hypot(v_r[in_band], v_z[in_band])).sum())
                                                      / m_band if m_band > 0.0 else 0.0)
    return row


def history_integrals(r, z, v_r, v_z, m, radius, density) -> dict:
    """The history columns of the module docstring from the points' (r, z), (v_r, v_z) and
    masses, for a body of initial radius `radius` (cm) and density `density` (g/cm³)."""
    r, z, v_r, v_z, m = (np.ascontiguousarray(a, dtype=np.float64) for a in (r, z, v_r, v_z, m))
    m_out, p_out, r_front = radial_integrals(r, v_r, m, OUTER_RADIUS_FACTOR * radius, FRONT_MASS_FRACTION)
    return {"outer.mass": m_out, "outer.momentum_r": p_out, "shape.front_radius": r_front,
            **late_flow_integrals(r, z, v_r, v_z, m, radius, density)}


def cylindrical(x, v):
    """(r, v_r) of 3D points x (n, 3) moving with v (n, 3), z the axis; v_r = 0 on the axis."""
    r = np.hypot(x[:, 0], x[:, 1])
    safe = np.where(r > 0.0, r, 1.0)
    v_r = np.where(r > 0.0, (x[:, 0] * v[:, 0] + x[:, 1] * v[:, 1]) / safe, 0.0)
    return r, v_r
