"""The FEM run: case → r–z mesh → explicit central-difference loop → run record (SPEC §5).

One step, from t^n (x^n, v^{n−1/2}, E^n per element):
  1. geometry at x^n (volume, ∂V/∂x, b, corner Jacobians: stop if one is ≤ 0);
  2. ρ = m_e/V, p from the shared EOS, rates and bulk viscosity q from v^n (predicted);
  3. nodal forces, a = f/M; history/snapshot at t^n; Δt = 0.9·min l/(Q + √(Q² + c²));
  4. v^{n+1/2} by the central difference, axis and wall constraints, x^{n+1};
  5. energy per element in closed form, dU = −(½(p^n + p^{n+1}) + q) dV + viscous work.
ALE mode rezones and remaps at the top of a step when the mesh degrades (ale.py), and may
erode an element the rezone cannot save (`_erode`).
"""
from __future__ import annotations

import math
import time

import numba
import numpy as np
from scipy import ndimage

from impact.case import Case, check_memory
from impact.interrupt import BlowUp, TimeLoop, check_energy_drift
from impact.eos import pressure_and_sound_speed
from impact.progress import advance, progress_bar
from impact.records import RunRecordWriter
from impact.schedule import OutputTimes

from .ale import grid_order, locate, max_swept_fraction, min_scaled_jacobian, remap, smooth_mesh
from .remesh import interpolate_nodal, overlap_remap, remeshed_nodes, remeshed_shape
from .contact import apply_constraints
from .forces import bulk_viscosity, hourglass_coefficient, nodal_forces, node_element_lists
from .integrate import (constrained_acceleration, count_unsound, energy_update, kinetic_energy,
                        element_transit_times, kinetic_energy_removed, resting_reaction, stable_time_step,
                        viscous_work, weighted_sum)
from .mesh import AxisymmetricMesh, build_mesh
from .operators import element_geometry, strain_rates, volume_rate



class ProbePoint:
    """A material point: its element and the shape-function weights at its (r, z)."""

    def __init__(self, name, r, z, mesh: AxisymmetricMesh):
        dr, dz = mesh.element_size
        nr, nz = mesh.shape
        i = min(int(r / dr), nr - 1)
        j = min(int(z / dz), nz - 1)
        corners = mesh.nodes[mesh.elements]
        lo = corners.min(axis=1)
        hit = np.flatnonzero((np.abs(lo[:, 0] - i * dr) < 1e-9 * dr) & (np.abs(lo[:, 1] - j * dz) < 1e-9 * dz))
        self.name, self.r0, self.z0 = name, r, z
        self.element = int(hit[0])
        nodes = mesh.elements[self.element]
        # Bilinear weights on the initial rectangle: N_a = (1 ± ξ)(1 ± η)/4.
        xi = (r - lo[self.element, 0]) / dr
        eta = (z - lo[self.element, 1]) / dz
        w = []
        for n in nodes:
            rn, zn = mesh.nodes[n]
            wr = xi if rn > lo[self.element, 0] + 0.5 * dr else 1.0 - xi
            wz = eta if zn > lo[self.element, 1] + 0.5 * dz else 1.0 - eta
            w.append(wr * wz)
        self.nodes, self.weights = nodes, np.array(w)

    def position(self, x):
        return self.weights @ x[self.nodes]

    def move_to(self, element, weights, conn):
        self.element, self.nodes, self.weights = element, conn[element], np.asarray(weights, dtype=float)

    def follow(self, x_old, x_new, conn, nr, nz):
        """A tracer (SPEC §5 ALE): the material point where the mesh carried it, found again
        in the rezoned mesh."""
        element, weights = locate(x_new, conn, self.position(x_old), self.element, nr, nz)
        if element >= 0:
            self.move_to(element, weights, conn)


def _rezoned(x, nr, nz, sweeps, min_quality, surface_weight, height_weight, fixed=None, alive=None):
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


def _remeshed(x, nr, nz, sweeps, min_quality, surface_weight, height_weight):
    """A new grid over the same body (reference_fem/remesh.py): counts that make the average
    element square, nodes at uniform logical spacing of the old grid, then smoothed as a
    rezone smooths. Returns (nodes, nr', nz')."""
    nr_new, nz_new = remeshed_shape(x, nr, nz)
    y = remeshed_nodes(x, nr, nz, nr_new, nz_new)
    y = smooth_mesh(y, nr_new, nz_new, sweeps, WALL_TOLERANCE, 0.5 * min_quality, surface_weight, height_weight)
    return y, nr_new, nz_new


def _grid_topology(x, nr, nz, case):
    """What a remeshed grid's connectivity gives the loop: conn (= grid order), order, the
    axis nodes, and the node → element lists of the force gather."""
    conn = grid_order(nr, nz)
    return (conn, conn, x[:, 0] <= 1e-12 * case.radius) + node_element_lists(conn, len(x))


# A node within this height of z = 0 rests on the wall (the contact lands nodes on it to round-off).
WALL_TOLERANCE = 1e-12


# The state a checkpoint holds; the geometry is a function of x and is recomputed on resume.
# (ALE changes element and nodal masses and moves the probes, so they are state too.)
STATE_ARRAYS = ("x", "v_half", "acc", "E", "m_el", "V0", "M", "probe_elements", "probe_weights", "pending_snapshots",
                "alive", "E_before")
STATE_NUMBERS = ("t", "step", "dt_prev", "dt_reference", "hourglass_energy", "contact_energy", "remap_energy", "rezones",
                 "wall_force", "energy0", "kinetic", "internal", "nr", "nz", "remeshes", "dt_remesh_reference",
                 "eroded_energy", "eroded_mass", "transit0")


# Below this many elements the kernels run on one thread (`threads_for`). On 2 cores, to
# 4 µs (element-steps/s, 1 thread : 2 threads): 1800 elements 2.63e6 : 2.46e6, 7200 elements
# 7.75e6 : 6.36e6, 28,800 elements 8.76e6 : 9.89e6; the records are the same bit for bit.
FEM_SERIAL_BELOW = 15000


def threads_for(n_elements: int) -> int:
    """The run's Numba threads: one below FEM_SERIAL_BELOW elements, where a parallel region's
    start and join cost more than its work, else all the process may use (NUMBA_NUM_THREADS).
    Fixed for the whole run and recorded (`threads`); the results do not depend on it."""
    return 1 if n_elements < FEM_SERIAL_BELOW else numba.config.NUMBA_NUM_THREADS


def run(case: Case, out_dir, quiet: bool = False, resume: bool = False, checkpoint_every: int = 0,
        initial_nodes=None, dt_scale: float = 1.0) -> dict:
    """Run the FEM reference on `case`, write the record to `out_dir`; return the summary.

    `resume` continues the interrupted record in `out_dir` from its checkpoint;
    `checkpoint_every` > 0 publishes a resumable record every that many steps.
    `initial_nodes` replaces the mesh's initial node positions and `dt_scale` multiplies the
    stable time step: both exist to force failures in tests, not for production runs.
    """
    before = numba.get_num_threads()
    try:
        return _run(case, out_dir, quiet, resume, checkpoint_every, initial_nodes, dt_scale)
    finally:
        numba.set_num_threads(before)


def _run(case, out_dir, quiet, resume, checkpoint_every, initial_nodes, dt_scale):
    wall_start = time.perf_counter()
    check_memory(case, "fem")
    mesh = build_mesh(case)
    conn = mesh.elements
    x = (mesh.nodes if initial_nodes is None else np.asarray(initial_nodes, dtype=float)).copy()
    n_nodes, n_el = mesh.n_nodes, mesh.n_elements
    numba.set_num_threads(threads_for(n_el))
    M = mesh.lumped_mass.copy()
    nr, nz = mesh.shape
    ale = case["fem.mode"] == "ale"
    by_corners = case["fem.validity"] == "corners"
    order = grid_order(nr, nz)
    eos = case.eos()
    rho0 = case.rho0
    q1, q2, qh = case["fem.bulk_q1"], case["fem.bulk_q2"], case["fem.hourglass_qh"]
    viscosity = case["material.viscosity"]
    t_end = case["fem.t_end"]
    every = case["fem.history_every"]
    radial_fixed = case["fem.uniaxial_strain"]
    wall_pulls = case["impact.wall"] == "bilateral"
    on_axis = mesh.nodes[:, 0] <= 1e-12 * case.radius
    node_start, node_elements, node_corners = node_element_lists(conn, n_nodes)

    volume, dvdx, b, area, r_c, length, min_jac = element_geometry(x, conn)
    V0 = volume.copy()
    m_el = rho0 * V0
    E = np.full(n_el, case["material.eos.E0"])
    v_half = np.zeros((n_nodes, 2))
    v_half[:, 1] = -case.velocity
    acc = np.zeros((n_nodes, 2))
    p = np.empty(n_el)
    c = np.empty(n_el)
    probes = [ProbePoint(pr.name, pr.r, pr.z, mesh) for pr in case.probes]

    writer = RunRecordWriter(out_dir, "fem", case.name, case.hash("fem"), resume=resume, t_end=t_end)
    times = OutputTimes(t_end, case["fem.snapshots"])
    t, step, dt_prev = 0.0, 0, 0.0
    # ALE erosion (fem.ale_erosion_dt_ratio): an element whose transit time falls below that
    # fraction of the first step's (transit0), or that folds between rezones, leaves the
    # body: no more stress, its nodes fixed in the rezone, its internal energy recorded as
    # energy.eroded; its mass stays on its nodes, so mass, momentum and kinetic energy do not jump.
    erosion_ratio = case["fem.ale_erosion_dt_ratio"] if ale else 0.0
    alive = np.ones(n_el, dtype=np.bool_)
    eroded_energy = eroded_mass = 0.0
    transit0 = math.inf
    E_before = E      # E before the last energy update (erosion of a folded element)
    hourglass_energy = 0.0
    contact_energy = 0.0   # kinetic energy the kinematic wall removes (inelastic node stops)
    remap_energy = 0.0     # what the ALE remap could not balance (reference_fem/ale.py)
    rezones = remeshes = 0
    dt_reference = math.inf   # ALE: the stable Δt after the last rezone (or the first step)
    dt_remesh_reference = math.inf   # ALE: the stable Δt after the last remesh (or the first step)
    wall_force = 0.0
    energy0 = None
    kinetic = internal = math.nan
    max_energy_error = case["fem.max_energy_error"]
    if resume:
        st = writer.checkpoint_state
        x, v_half, acc, E, m_el, V0, M, probe_elements, probe_weights, pending, alive, E_before = (
            st[k].copy() for k in STATE_ARRAYS)
        times.pending = (times.pending_after(case["fem.snapshots"], [ts for ts, _ in writer.snapshots])
                         if writer.extending else pending.tolist())
        (t, dt_prev, dt_reference, hourglass_energy, contact_energy, remap_energy, wall_force, energy0, kinetic,
         internal, eroded_energy, eroded_mass, transit0) = (
            float(st[k]) for k in ("t", "dt_prev", "dt_reference", "hourglass_energy", "contact_energy", "remap_energy",
                                   "wall_force", "energy0", "kinetic", "internal", "eroded_energy", "eroded_mass",
                                   "transit0"))
        step, rezones, remeshes = int(st["step"]), int(st["rezones"]), int(st["remeshes"])
        dt_remesh_reference = float(st["dt_remesh_reference"])
        if remeshes:
            nr, nz = int(st["nr"]), int(st["nz"])
            conn, order, on_axis, node_start, node_elements, node_corners = _grid_topology(x, nr, nz, case)
            n_nodes, n_el = len(x), nr * nz
            p, c = np.empty(n_el), np.empty(n_el)
        for pp, k, w in zip(probes, probe_elements, probe_weights):
            pp.move_to(int(k), w, conn)
        volume, dvdx, b, area, r_c, length, min_jac = element_geometry(x, conn)

    def state():
        """The loop's state now, keyed as STATE_ARRAYS + STATE_NUMBERS."""
        return dict(x=x, v_half=v_half, acc=acc, E=E, m_el=m_el, V0=V0, M=M,
                    probe_elements=np.array([pp.element for pp in probes], dtype=np.int64),
                    probe_weights=np.array([pp.weights for pp in probes]).reshape(len(probes), 4),
                    pending_snapshots=np.array(times.pending, dtype=float), alive=alive, E_before=E_before,
                    eroded_energy=eroded_energy, eroded_mass=eroded_mass, transit0=transit0,
                    t=t, step=step, dt_prev=dt_prev, dt_reference=dt_reference, hourglass_energy=hourglass_energy,
                    contact_energy=contact_energy, remap_energy=remap_energy, rezones=rezones,
                    nr=nr, nz=nz, remeshes=remeshes, dt_remesh_reference=dt_remesh_reference,
                    wall_force=wall_force, energy0=energy0, kinetic=kinetic, internal=internal)

    step0 = step
    # The record's final checkpoint (SPEC §3, extending a run): the state at the top of the
    # first step the end time shapes. Its arrays are kept by reference at each top (those the
    # step changes in place before its Δt is known, copied), and copied when that step is known.
    final = {}
    with TimeLoop(writer, "reference_fem", checkpoint_every, t, step,
                  None if quiet else progress_bar(t_end, "fem")) as loop:
        while True:
            # Stop requests and periodic checkpoints at the top of a step (state whole).
            if energy0 is not None and loop.at_step_top(t, step, time.perf_counter() - wall_start, state):
                break
            top = None
            # (Only near the end: a stable step does not grow eightfold from one step to the next.)
            if energy0 is not None and "state" not in final and t + 8.0 * dt_prev >= t_end:
                top = dict(state(), alive=alive.copy(), E=E.copy(), E_before=E_before.copy(),
                           history_rows=len(writer.rows), snapshot_count=len(writer.snapshots))
            if erosion_ratio > 0.0:
                # Before a rezone, which must not carry a folded element as a live one.
                folded = alive & ((min_jac if by_corners else volume) <= 0.0)
                if folded.any():
                    eroded_energy, eroded_mass = _erode(folded, alive, E, E_before, V0, m_el, eroded_energy,
                                                        eroded_mass)
            if ale and step % case["fem.ale_check_every"] == 0 and step > 0 and (
                    dt_prev < case["fem.ale_dt_ratio"] * dt_reference
                    or min_scaled_jacobian(x, nr, nz, alive) < case["fem.ale_min_quality"]):
                # Rezone and remap (SPEC §5 ALE): the state moves to a smoother mesh.
                smoothing = (case["fem.ale_sweeps"], case["fem.ale_min_quality"], case["fem.ale_surface"],
                             case["fem.ale_surface_height"])
                eroded = not alive.all()
                fixed = np.zeros(len(x), dtype=np.bool_)
                fixed[conn[~alive].ravel()] = True
                x_new = _rezoned(x, nr, nz, *smoothing, fixed, alive)
                U = E * V0
                # (A remesh would carry eroded elements into new ones: not with erosion.)
                if case["fem.ale_remesh"] and not eroded and (x_new is None
                                               or dt_prev < case["fem.ale_remesh_dt_ratio"] * dt_remesh_reference):
                    # Remesh (reference_fem/remesh.py): a new grid when the rezone cannot keep
                    # the old one, or the stable Δt has fallen far below its value at the last.
                    x_new, nr_new, nz_new = _remeshed(x, nr, nz, *smoothing)
                    m_el, U, M, v_half, lost = overlap_remap(x, nr, nz, x_new, nr_new, nz_new, m_el, U, M, v_half,
                                                             x_new[:, 0] <= 1e-12 * case.radius,
                                                             x_new[:, 1] <= WALL_TOLERANCE)
                    acc = interpolate_nodal(x, order, nr, nz, acc, x_new)
                    nr, nz = nr_new, nz_new
                    conn, order, on_axis, node_start, node_elements, node_corners = _grid_topology(x_new, nr, nz, case)
                    n_nodes, n_el = len(x_new), nr * nz
                    p, c = np.empty(n_el), np.empty(n_el)
                    alive = np.ones(n_el, dtype=np.bool_)
                    remeshes += 1
                    dt_remesh_reference = math.inf
                elif x_new is not None:
                    # A nearly empty (cavitated) element can be emptied by the sum of its faces'
                    # outflows even at first order: then the rezone moves half as far, and is
                    # skipped this time if that does not help.
                    for _ in range(4):
                        remapped = remap(x, x_new, nr, nz, order, m_el, U, M, v_half, on_axis,
                                         x[:, 1] <= WALL_TOLERANCE, alive)
                        if (remapped[0] > 0.0).all() and (remapped[2] > 0.0).all():
                            m_el, U, M, v_half, lost = remapped
                            rezones += 1
                            break
                        x_new = x + 0.5 * (x_new - x)
                    else:
                        x_new = None
                if x_new is not None:
                    remap_energy += lost
                    for pp in probes:
                        pp.follow(x, x_new, conn, nr, nz)
                    x = x_new
                    V0 = m_el / rho0
                    E = E_before = U / V0
                    volume, dvdx, b, area, r_c, length, min_jac = element_geometry(x, conn)
                    dt_reference = math.inf   # the next step's Δt becomes the reference
            invalid = min_jac if by_corners else volume
            dead = None if alive.all() else ~alive
            if dead is None:
                rho = m_el / np.abs(volume)
            else:
                # An eroded element's volume may be ≤ 0: the EOS sees it at rest (ρ0, E = 0).
                rho = np.where(dead, rho0, m_el / np.where(dead, 1.0, np.abs(volume)))
                invalid = np.where(dead, math.inf, invalid)
            # E is per initial volume; the shared EOS takes e = E/ρ0 per mass.
            pressure_and_sound_speed(rho, E / rho0, eos, p, c)
            if dead is not None:
                p[dead], c[dead] = 0.0, 0.0
                rho[dead] = 0.0      # in the records: no material of the body there any more
                b[dead], dvdx[dead] = 0.0, 0.0   # a flattened element's gradients are not finite
            if invalid.min() <= 0.0:
                e_bad = int(np.argmin(invalid))
                loop.status = "element_inverted"
                what = (f"corner Jacobian {min_jac[e_bad]:.3g} cm^2" if by_corners
                        else f"one-point volume {volume[e_bad]:.3g} cm^3")
                loop.message = (f"element {e_bad} inverted at t = {t:.6g} us (step {step}): {what}, "
                                f"nodes {conn[e_bad].tolist()} at {x[conn[e_bad]].round(5).tolist()}")
                # The state at the inversion stays in the records (velocity v^{n−1/2}).
                kinetic, internal = kinetic_energy(M, v_half), weighted_sum(E, V0)
                energy0 = kinetic + internal if energy0 is None else energy0
                writer.add_history(_history_row(t, x, v_half, p, rho, probes, kinetic, internal,
                                                hourglass_energy, contact_energy, remap_energy, wall_force,
                                                eroded_energy, _body(x, alive, nr, nz, conn, m_el)))
                break
            # Rates, q and hourglass forces from v^n predicted with the last acceleration.
            v_pred = v_half + 0.5 * dt_prev * acc
            rates = strain_rates(v_pred, conn, b, r_c)
            vol_rate = volume_rate(v_pred, conn, dvdx) / (volume if dead is None else np.where(dead, 1.0, volume))
            if erosion_ratio > 0.0 and energy0 is not None:
                thin = alive & (element_transit_times(length, c, vol_rate, q1, q2) < erosion_ratio * transit0)
                if thin.any():
                    eroded_energy, eroded_mass = _erode(thin, alive, E, E_before, V0, m_el, eroded_energy,
                                                        eroded_mass)
                    dead = ~alive
                    rho[dead] = 0.0
            if dead is not None:
                p[dead], c[dead], vol_rate[dead], rates[dead] = 0.0, 0.0, 0.0, 0.0
            q = bulk_viscosity(rho, length, c, vol_rate, q1, q2)
            hg_coef = hourglass_coefficient(qh, rho, c, r_c, area)
            if dead is not None:
                hg_coef[dead] = 0.0
            force, hg_power = nodal_forces(x, v_pred, conn, dvdx, p + q, b, volume, r_c, rates,
                                           viscosity, hg_coef, node_start, node_elements, node_corners)
            # Constraints act on the acceleration too, so v^n (records, kinetic energy) and
            # the free velocity below respect them: v_r = 0 on the axis (or everywhere in
            # the uniaxial mode), and a node resting on the wall is not pulled into it.
            acc, held = constrained_acceleration(force, M, x, on_axis, radial_fixed, wall_pulls)
            reaction = resting_reaction(force, M, held)
            v_now = v_half + 0.5 * dt_prev * acc   # v^n for the records (paper eq. 8)

            kinetic, internal = kinetic_energy(M, v_now), weighted_sum(E, V0)
            if energy0 is None:
                energy0 = kinetic + internal + hourglass_energy + contact_energy + remap_energy + eroded_energy
                transit0 = stable_time_step(length, c, vol_rate, q1, q2)
            snap_now = times.snapshot_due(t)
            last = times.finished(t)
            if step % every == 0 or snap_now or last:
                writer.add_history(_history_row(t, x, v_now, p, rho, probes, kinetic, internal,
                                                hourglass_energy, contact_energy, remap_energy, wall_force,
                                                eroded_energy, _body(x, alive, nr, nz, conn, m_el)))
            if snap_now:
                _snapshot(writer, t, x, v_now, p, rho, conn, len(x), alive)
                times.snapshot_taken()
            if (count_unsound(x, v_now, E, rho, p) if dead is None
                    else count_unsound(x, v_now, E[alive], rho[alive], p[alive])):
                raise BlowUp(_diagnose(t, x, v_now, E, np.where(alive, rho, 1.0), p, conn))
            if eroded_mass > case["fem.ale_max_eroded_mass"] * M.sum():
                loop.status = "failed"
                loop.message = (f"eroded mass {eroded_mass / M.sum():.3%} of the total at t = {t:.6g} us (step {step}) "
                                f"exceeds fem.ale_max_eroded_mass = {case['fem.ale_max_eroded_mass']}")
                break
            check_energy_drift(kinetic + internal + hourglass_energy + contact_energy + remap_energy + eroded_energy,
                               energy0,
                               max_energy_error,
                               "fem.max_energy_error", t, lambda: _largest_energy_element(E, rho, p, x, conn))
            if last:
                break

            dt = dt_scale * case["fem.courant"] * stable_time_step(length, c, vol_rate, q1, q2)
            if dt_reference == math.inf:
                dt_reference = dt
            if dt_remesh_reference == math.inf:
                dt_remesh_reference = dt
            dt, t_next = times.step(t, dt)
            if times.shaped_by_end and top is not None:
                final["state"] = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in top.items()}
            dt_mean = 0.5 * (dt_prev + dt)
            v_half += dt_mean * acc
            v_free = v_half.copy()
            wall_dv = apply_constraints(x, v_half, dt, on_axis, radial_fixed, wall_pulls)
            wall_force = reaction + weighted_sum(M, wall_dv) / dt_mean
            # LS-DYNA reports this as sliding-interface energy: ½M(|v_free|² − |v|²) of the
            # constrained nodes, so the balance K + I + hourglass + contact is closed.
            contact_energy += kinetic_energy_removed(M, v_free, v_half)
            hourglass_energy += dt * float(hg_power.sum())
            work = viscous_work(rates, volume, viscosity, dt)
            x += dt * v_half
            volume_old = volume
            volume, dvdx, b, area, r_c, length, min_jac = element_geometry(x, conn)
            E_before = E
            E = energy_update(E, V0, volume_old, volume, p, q,
                              m_el / volume if dead is None else np.where(dead, rho0, m_el / np.where(dead, 1.0, volume)),
                              work, eos)
            if dead is not None:
                E[dead] = 0.0
            t = t_next
            step += 1
            dt_prev = dt
            advance(loop.bar, t, step, dt)
    status, message = loop.status, loop.message
    wall_s = time.perf_counter() - wall_start
    energy_now = kinetic + internal + hourglass_energy + contact_energy + remap_energy + eroded_energy
    checkpoint = loop.checkpoint
    if status == "complete":
        message = f"reached t_end = {t_end} us in {step} steps"
        checkpoint = final.get("state")   # a complete record can be extended from it
    extra = {
        "n_elements": n_el, "n_nodes": n_nodes, "element_size": list(mesh.element_size),
        "element_steps_per_s": n_el * (step - step0) / wall_s if wall_s > 0 else 0.0,
        "resumed_from_step": step0 if resume else None,
        "signal": loop.signal_name or None,
        "energy_initial": energy0, "energy_final": energy_now,
        "energy_relative_error": (energy_now - energy0) / energy0 if energy0 else 0.0,
        "hourglass_energy": hourglass_energy, "contact_energy": contact_energy,
        "threads": numba.get_num_threads(),
        "mode": case["fem.mode"], "validity": case["fem.validity"], "rezones": rezones, "remeshes": remeshes,
        "grid_final": [nr, nz],
        "remap_energy": remap_energy,
        "eroded_elements": int((~alive).sum()), "eroded_energy": eroded_energy,
        "eroded_mass_fraction": eroded_mass / float(M.sum()),
        "mass_total": float(M.sum()),
        "probes": {pp.name: {"element": pp.element, "r0": pp.r0, "z0": pp.z0} for pp in probes},
        "resolved_case": case.to_dict(),
        "t_end": t_end,
    }
    writer.finish(status, message, t, step, wall_s, checkpoint_state=checkpoint, **extra)
    return dict(extra, status=status, message=message, t_reached=t, steps=step, wall_s=wall_s)


def _largest_energy_element(E, rho, p, x, conn):
    """The energy check's culprit: the element of largest internal energy, as words."""
    k = int(np.nanargmax(np.where(np.isfinite(E), np.abs(E), np.inf)))
    return (f"largest internal energy in element {k}: E = {E[k]:.6g}, rho = {rho[k]:.6g}, p = {p[k]:.6g}, "
            f"nodes {conn[k].tolist()} at {x[conn[k]].tolist()}")


def _diagnose(t, x, v, E, rho, p, conn):
    """The first node or element in a non-physical state, as a sentence; None if all are sound."""
    node_bad = ~(np.isfinite(x).all(axis=1) & np.isfinite(v).all(axis=1))
    if node_bad.any():
        i = int(np.argmax(node_bad))
        return f"non-finite state at t = {t:.6g} us: node {i} at x = {x[i].tolist()}, v = {v[i].tolist()}"
    element_bad = ~(np.isfinite(E) & np.isfinite(p) & np.isfinite(rho))
    if element_bad.any():
        k = int(np.argmax(element_bad))
        return (f"non-finite state at t = {t:.6g} us: element {k} (nodes {conn[k].tolist()}): E = {E[k]!r}, "
                f"rho = {rho[k]!r}, p = {p[k]!r}")
    if (rho <= 0.0).any():
        k = int(np.argmax(rho <= 0.0))
        return f"density <= 0 at t = {t:.6g} us: element {k} (nodes {conn[k].tolist()}): rho = {rho[k]!r}"
    below = x[:, 1] < -1e-9
    if below.any():
        i = int(np.argmax(below))
        return f"node below the wall z = 0 at t = {t:.6g} us: node {i} at x = {x[i].tolist()}, v = {v[i].tolist()}"
    return None


def _erode(which, alive, E, E_before, V0, m_el, eroded_energy, eroded_mass):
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


def _body(x, alive, nr, nz, conn, m_el):
    """(largest r, largest z, detached mass fraction) of the body still connected to the
    axis (SPEC §5 shape measures): the live elements face-connected to an axis element.
    Eroded elements count as detached; their mass stays on their nodes."""
    if alive.all():
        return float(x[:, 0].max()), float(x[:, 1].max()), 0.0
    labels, _ = ndimage.label(alive.reshape(nr, nz))
    on_axis = np.unique(labels[0][labels[0] > 0])
    body = np.isin(labels.ravel(), on_axis)
    if not body.any():
        return math.nan, math.nan, 1.0
    nodes = np.unique(conn[body].ravel())
    return (float(x[nodes, 0].max()), float(x[nodes, 1].max()),
            1.0 - float(m_el[body].sum()) / float(m_el.sum()))


def _history_row(t, x, v, p, rho, probes, kinetic, internal, hourglass, contact, remap_energy, wall_force,
                 eroded_energy, body):
    row = {"t": t}
    for pp in probes:
        w, nodes = pp.weights, pp.nodes
        r_now = float((w * x[nodes, 0]).sum())
        # An eroded element carries no pressure and holds no body: its probe's p and ρ are
        # undefined (its motion, from the nodes, goes on).
        gone = rho[pp.element] == 0.0
        row[f"{pp.name}.p"] = math.nan if gone else p[pp.element]
        row[f"{pp.name}.rho"] = math.nan if gone else rho[pp.element]
        row[f"{pp.name}.ur"] = r_now - pp.r0
        row[f"{pp.name}.vr"] = float((w * v[nodes, 0]).sum())
        row[f"{pp.name}.vz"] = float((w * v[nodes, 1]).sum())
    row["energy.kinetic"] = kinetic
    row["energy.internal"] = internal
    row["energy.hourglass"] = hourglass
    row["energy.contact"] = contact
    row["energy.remap"] = remap_energy
    row["energy.eroded"] = eroded_energy
    row["energy.total"] = kinetic + internal + hourglass + contact + remap_energy + eroded_energy
    row["wall.force"] = wall_force
    row["shape.radius"] = float(x[:, 0].max())
    row["shape.height"] = float(x[:, 1].max())
    # Without erosion the mesh is one connected body, and its extent is the body's.
    row["shape.radius_body"], row["shape.height_body"], row["shape.detached_mass"] = body
    return row


def _snapshot(writer, t, x, v, p, rho, conn, n_nodes, alive):
    # Element values to nodes by plain averaging, for the point data the contract asks for.
    count = np.bincount(conn.ravel(), minlength=n_nodes).astype(float)
    p_node = np.bincount(conn.ravel(), weights=np.repeat(p, 4), minlength=n_nodes) / count
    rho_node = np.bincount(conn.ravel(), weights=np.repeat(rho, 4), minlength=n_nodes) / count
    points = np.column_stack([x, np.zeros(len(x))])
    velocity = np.column_stack([v, np.zeros(len(v))])
    writer.add_snapshot(t, points, {"pressure": p_node, "density": rho_node, "velocity": velocity},
                        cells=[("quad", conn)],
                        cell_data={"pressure": [p], "density": [rho], "eroded": [(~alive).astype(float)]})
