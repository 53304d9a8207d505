"""The ALE driver (design §5 "ALE"): when the mesh degrades, rezone (Winslow smoothing,
stepped back until valid) and remap conservatively, or move to a new grid (remesh); and
erode the elements that fold or whose time step collapses. Called by reference_fem/run.py's
step once per step, before the forces."""
from __future__ import annotations

import math

import numpy as np

from .ale import max_swept_fraction, remap
from .grid import WALL_TOLERANCE
from .smoothing import min_scaled_jacobian, smooth_mesh
from .remesh import interpolate_nodal, overlap_remap, remeshed_nodes, remeshed_shape


def rezoned(x, nr, nz, sweeps, min_quality, surface_weight, height_weight, fixed=None, alive=None):
    """The smoothed mesh, stepped back towards x (halving the step) until its worst scaled
    Jacobian is at least min(now, min_quality/2): Winslow evens out sizes and may give up
    some angle in the elements on the free surface, whose outer nodes it does not move;
    None when even a small step fails. `fixed` nodes stay, and only `alive` elements count
    (erosion)."""
    target = smooth_mesh(x, nr, nz, sweeps, WALL_TOLERANCE, 0.5 * min_quality, surface_weight, height_weight,
                         fixed, alive)
    quality_now = min(min_scaled_jacobian(x, nr, nz, alive), 0.5 * min_quality)
    theta = 1.0
    # The remap's Courant number: no face may sweep more than this fraction of an element.
    swept = max_swept_fraction(x, target, nr, nz)
    if swept > MAX_SWEPT_FRACTION:
        theta = MAX_SWEPT_FRACTION / swept
    for _ in range(6):
        trial = x + theta * (target - x)
        quality = min_scaled_jacobian(trial, nr, nz, alive)
        if quality > 0.0 and quality >= quality_now:
            return trial
        theta *= 0.5
    return None


MAX_SWEPT_FRACTION = 0.25


def remeshed(x, nr, nz, sweeps, min_quality, surface_weight, height_weight):
    """A new grid over the same body (reference_fem/remesh.py): counts that make the average
    element square, nodes at uniform logical spacing of the old grid, then smoothed as a
    rezone smooths. Returns (nodes, nr', nz')."""
    nr_new, nz_new = remeshed_shape(x, nr, nz)
    y = remeshed_nodes(x, nr, nz, nr_new, nz_new)
    y = smooth_mesh(y, nr_new, nz_new, sweeps, WALL_TOLERANCE, 0.5 * min_quality, surface_weight, height_weight)
    return y, nr_new, nz_new


def rezone_if_due(s, case, cfg):
    """ALE (design §5): erode what folded since the last step, then rezone and remap when the
    mesh degrades (the stable Δt fell below fem.ale_dt_ratio of its reference, or a corner's
    scaled Jacobian below fem.ale_min_quality), or remesh (reference_fem/remesh.py)."""
    volume, min_jac = s.geometry.volume, s.geometry.min_jac
    if cfg.erosion_ratio > 0.0:
        # Before a rezone, which must not carry a folded element as a live one.
        folded = s.alive & ((min_jac if cfg.by_corners else volume) <= 0.0)
        if folded.any():
            ledger = s.ledger
            ledger.eroded_energy, ledger.eroded_mass = erode(folded, s.alive, s.E, s.E_before, s.V0, s.m_el,
                                                             ledger.eroded_energy, ledger.eroded_mass)
    if not (cfg.ale and s.step % case["fem.ale_check_every"] == 0 and s.step > 0 and (
            s.dt_prev < case["fem.ale_dt_ratio"] * s.dt_reference
            or min_scaled_jacobian(s.x, s.nr, s.nz, s.alive) < case["fem.ale_min_quality"])):
        return
    x, nr, nz = s.x, s.nr, s.nz
    smoothing = (case["fem.ale_sweeps"], case["fem.ale_min_quality"], case["fem.ale_surface"],
                 case["fem.ale_surface_height"])
    eroded = not s.alive.all()
    fixed = np.zeros(len(x), dtype=np.bool_)
    fixed[s.conn[~s.alive].ravel()] = True
    x_new = rezoned(x, nr, nz, *smoothing, fixed, s.alive)
    U = s.E * s.V0
    # (A remesh would carry eroded elements into new ones: not with erosion.)
    if case["fem.ale_remesh"] and not eroded and (x_new is None
                                                  or s.dt_prev < case["fem.ale_remesh_dt_ratio"] * s.dt_remesh_reference):
        # Remesh: a new grid when the rezone cannot keep the old one, or the stable Δt has
        # fallen far below its value at the last.
        x_new, nr_new, nz_new = remeshed(x, nr, nz, *smoothing)
        s.m_el, U, s.M, s.v_half, lost = overlap_remap(x, nr, nz, x_new, nr_new, nz_new, s.m_el, U, s.M, s.v_half,
                                                       x_new[:, 0] <= 1e-12 * case.radius,
                                                       x_new[:, 1] <= WALL_TOLERANCE)
        s.acc = interpolate_nodal(x, s.order, nr, nz, s.acc, x_new)
        s.set_grid(x_new, nr_new, nz_new, case)
        s.alive = np.ones(s.n_elements, dtype=np.bool_)
        s.remeshes += 1
        s.dt_remesh_reference = math.inf
    elif x_new is not None:
        # A nearly empty (cavitated) element can be emptied by the sum of its faces'
        # outflows even at first order: then the rezone moves half as far, and is skipped
        # this time if that does not help.
        for _ in range(4):
            remapped = remap(x, x_new, nr, nz, s.order, s.m_el, U, s.M, s.v_half, s.on_axis,
                             x[:, 1] <= WALL_TOLERANCE, s.alive)
            if (remapped[0] > 0.0).all() and (remapped[2] > 0.0).all():
                s.m_el, U, s.M, s.v_half, lost = remapped
                s.rezones += 1
                break
            x_new = x + 0.5 * (x_new - x)
        else:
            x_new = None
    if x_new is not None:
        s.ledger.remap_energy += lost
        for pp in s.probes:
            pp.follow(x, x_new, s.conn, s.nr, s.nz)
        s.probe_table = None
        s.x = x_new
        s.V0 = s.m_el / cfg.rho0
        s.E = s.E_before = U / s.V0
        s.update_geometry()
        s.dt_reference = math.inf   # the next step's Δt becomes the reference


def erode(which, alive, E, E_before, V0, m_el, eroded_energy, eroded_mass):
    """Take `which` elements out of the body (in place: alive, E); returns the running
    eroded internal energy and mass. LS-DYNA erodes a solid whose time step falls below
    TSMIN the same way (*CONTROL_TERMINATION DTMIN with *CONTROL_TIMESTEP ERODE = 1).

    An element leaves with the energy it had before the last step's update (E_before): the
    step that flattened or folded it took its volume to (or through) zero, where the
    closed-form update of a nearly empty volume means nothing (one gave 2 % of the total)."""
    E[which] = E_before[which]
    alive[which] = False
    eroded_energy += float((E[which] * V0[which]).sum())
    eroded_mass += float(m_el[which].sum())
    E[which] = 0.0
    return eroded_energy, eroded_mass
