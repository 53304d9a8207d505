"""The SPH run: case → particles → time loop → run record (SPEC §3, §4).

One step, from t^n (x^n, v^{n−1/2}, ρ^n, e^n, h^n):
  1. EOS: p^n, c^n from ρ^n, e^n (impact.eos);
  2. wall ghosts and the neighbour list at x^n;
  3. a^n from the momentum equation; v^n for the records; history/snapshot at t^n;
  4. Δt^{n+1/2} by CFL; v^{n+1/2} by the central difference;
  5. ρ̇, ė, ḣ from v^{n+1/2}; x, ρ, e, h advance to t^{n+1}.
"""
from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
from numba import njit, prange

from impact.case import Case, check_memory
from impact.interrupt import BlowUp, TimeLoop, check_energy_drift
from impact.eos import pressure_and_sound_speed
from impact.progress import advance, progress_bar
from impact.records import PROBE_QUANTITIES, RunRecordWriter
from impact.schedule import OutputTimes

from .integrate import cfl_time_step, energy_update, kinetic_and_internal_energy
from .kernels import KERNEL_IDS, SUPPORT
from .layout import Layout, build_layout
from .neighbours import build_cells, neighbour_list
from .rates import (balsara_factor, continuity_and_heating_rates, default_chunks, momentum_rate,
                    smoothing_length_rate, summation_density, viscosity_switch_rate)
from .wall import drift, mirror_sources, mirrored_velocity, stop_at_wall, unilateral_wall_rate, with_ghosts

@dataclasses.dataclass
class ProbeParticles:
    name: str
    index: int           # the particle that starts nearest the probe point
    ring: np.ndarray     # every particle of that particle's ring and layer
    r0: float
    z0: float


def resolve_probes(case: Case, layout: Layout) -> list[ProbeParticles]:
    """Each probe → the particle starting nearest its (r, z), ties to the lowest index."""
    x0 = layout.position
    r0 = np.hypot(x0[:, 0], x0[:, 1])
    out = []
    for probe in case.probes:
        d2 = (r0 - probe.r) ** 2 + (x0[:, 2] - probe.z) ** 2
        i = int(np.argmin(d2))
        out.append(ProbeParticles(probe.name, i, np.flatnonzero(layout.ring == layout.ring[i]),
                                  float(r0[i]), float(x0[i, 2])))
    return out


@njit(cache=True, parallel=True)
def verlet_drift(x, x_build, h, h_build):
    """Largest displacement plus largest growth of h since the neighbour list was built."""
    moved = 0.0
    grown = 0.0
    for i in prange(h.shape[0]):   # max is exact: the parallel result is the serial one
        d = (x[i, 0] - x_build[i, 0]) ** 2 + (x[i, 1] - x_build[i, 1]) ** 2 + (x[i, 2] - x_build[i, 2]) ** 2
        moved = max(moved, d)
        grown = max(grown, h[i] - h_build[i])
    return math.sqrt(moved) + grown


def _largest_energy_particle(x, v, rho, e, h, particle_id):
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


def _diagnose(x, v, rho, e, h, h0, t, particle_id):
    """First particle in a non-physical state, as a sentence; None if all are sound."""
    if count_bad_particles(x, v, rho, e, h, h0) == 0:
        return None
    check, i = first_bad_particle(x, v, rho, e, h, h0)
    what = BAD_STATES[check] + (f" = {h0:.4g} cm" if check == 2 else "")
    return (f"{what} at t = {t:.6g} us: particle {particle_id[i]} at x = {x[i].tolist()}, v = {v[i].tolist()}, "
            f"rho = {rho[i]:.6g}, e = {e[i]:.6g}, h = {h[i]:.6g}")


# The state a checkpoint holds: with it, a resumed run repeats the uninterrupted one bit for
# bit (the Verlet list and the pair-block count included, as they fix the order of sums).
STATE_ARRAYS = ("x", "v_half", "m", "rho", "e", "h", "alpha", "balsara", "acc", "particle_id", "position_of",
                "x_build", "h_build", "src", "start", "index", "pending_snapshots")
STATE_NUMBERS = ("t", "step", "dt_prev", "n_builds", "expected_pairs", "energy0", "dt_min", "dt_max",
                 "n_chunks", "kinetic", "internal", "contact_energy", "wall_stop_force", "body_radius",
                 "body_height", "body_detached")


def run(case: Case, out_dir, quiet: bool = False, resume: bool = False, checkpoint_every: int = 0,
        dt_scale: float = 1.0) -> dict:
    """Run the SPH method on `case` and write the run record to `out_dir`. Returns the summary.

    `resume` continues the interrupted record in `out_dir` from its checkpoint;
    `checkpoint_every` > 0 publishes a resumable record every that many steps. `dt_scale`
    multiplies the CFL time step: it exists to force blow-ups in tests, not for production.
    """
    wall_start = time.perf_counter()
    check_memory(case, "sph")
    layout = build_layout(case)
    n = layout.n
    kid = KERNEL_IDS[case["sph.kernel"]]
    alpha_max, beta_max, eta2 = case["sph.av_alpha"], case["sph.av_beta"], case["sph.av_eta2"]
    # The dissipation option (sph.av_switch): Morris–Monaghan evolves α per particle;
    # Balsara multiplies α and β by the shear limiter f (from the last continuity pass).
    switch = case["sph.av_switch"] in ("morris_monaghan", "morris_monaghan_balsara")
    limiter = case["sph.av_switch"] in ("balsara", "morris_monaghan_balsara")
    wall_pulls = case["impact.wall"] == "bilateral"
    alpha_min = min(case["sph.av_alpha_min"], alpha_max)
    viscosity = case["material.viscosity"]
    eos = case.eos()
    rho0 = case.rho0
    t_end = case["sph.t_end"]
    courant = case["sph.courant"]
    every = case["sph.history_every"]
    body_every = case["sph.body_every"]
    body = None   # (radius, height, detached mass) of the body connected to the axis
    use_summation = case["sph.density"] == "summation"

    x = layout.position.copy()
    v_half = np.zeros((n, 3))
    v_half[:, 2] = -case.velocity
    m = layout.mass
    rho = np.full(n, rho0)
    e = np.full(n, case["material.eos.E0"] / rho0)
    h0 = case["sph.h_factor"] * layout.spacing
    h = np.full(n, h0)
    # With the switch, α starts at its maximum: the impact is a shock along the whole wall.
    alpha = np.full(n, alpha_max)
    balsara = np.ones(n)   # f = 1 at the start: the impact compresses the whole bottom face
    p = np.empty(n)
    c = np.empty(n)
    probes = resolve_probes(case, layout)
    probe_table = ProbeTable(probes)

    max_energy_error = case["sph.max_energy_error"]
    writer = RunRecordWriter(out_dir, "sph", case.name, case.hash("sph"), resume=resume)
    times = OutputTimes(t_end, case["sph.snapshots"])
    t, step, dt_prev = 0.0, 0, 0.0
    skin = case["sph.neighbour_skin"] * h0
    x_build = h_build = None
    n_builds = 0
    expected_pairs = 0   # the last list's length: room for the next one-pass search
    acc = np.zeros((n, 3))
    particle_id = np.arange(n, dtype=np.int64)   # the layout's index of each stored particle
    position_of = np.arange(n, dtype=np.int64)   # where each layout particle is stored now
    energy0 = None
    dt_min, dt_max = math.inf, 0.0
    # Pair blocks per kernel call: one per thread. The sums depend on this number (not on
    # thread timing), so a run is bitwise reproducible on the same machine and threads.
    n_chunks = default_chunks()
    kinetic = internal = math.nan
    contact_energy = 0.0   # kinetic energy the wall removes when it stops a particle (SPEC §4)
    wall_stop_force = 0.0  # Σ m Δv_z/Δt of the last step's wall stops, part of wall.force
    src = start = index = np.zeros(0, dtype=np.int64)
    if resume:
        st = writer.checkpoint_state
        (x, v_half, m, rho, e, h, alpha, balsara, acc, particle_id, position_of, x_build, h_build, src, start,
         index, pending) = (st[k] for k in STATE_ARRAYS)
        times.pending = pending.tolist()
        t, dt_prev, energy0, dt_min, dt_max, kinetic, internal, contact_energy, wall_stop_force = (
            float(st[k]) for k in ("t", "dt_prev", "energy0", "dt_min", "dt_max", "kinetic", "internal",
                                   "contact_energy", "wall_stop_force"))
        body = tuple(float(st[k]) for k in ("body_radius", "body_height", "body_detached"))
        step, n_builds, expected_pairs, n_chunks = (int(st[k]) for k in ("step", "n_builds", "expected_pairs", "n_chunks"))

    def state():
        """The loop's state now, keyed as STATE_ARRAYS + STATE_NUMBERS."""
        return dict(x=x, v_half=v_half, m=m, rho=rho, e=e, h=h, alpha=alpha, balsara=balsara, acc=acc,
                    particle_id=particle_id,
                    position_of=position_of, x_build=x_build, h_build=h_build, src=src, start=start,
                    index=index, pending_snapshots=np.array(times.pending, dtype=float), t=t, step=step,
                    dt_prev=dt_prev, n_builds=n_builds, expected_pairs=expected_pairs, energy0=energy0,
                    dt_min=dt_min, dt_max=dt_max, n_chunks=n_chunks, kinetic=kinetic, internal=internal,
                    contact_energy=contact_energy, wall_stop_force=wall_stop_force,
                    body_radius=body[0], body_height=body[1], body_detached=body[2])

    step0 = step
    loop_start = time.perf_counter()
    with TimeLoop(writer, "sph", checkpoint_every, t, step, None if quiet else progress_bar(t_end, "sph")) as loop:
        while True:
            # Stop requests and periodic checkpoints are served at the top of a step, where
            # the state is whole (none before the first neighbour list).
            if x_build is not None and loop.at_step_top(t, step, time.perf_counter() - wall_start, state):
                break
            # (No BLAS in this loop: OpenBLAS threads spin after each call and take the
            # cores the Numba kernels need.)
            # Verlet list: pairs within h_I + h_J + skin at the last build stay complete
            # while 2(largest displacement + largest growth of h) < skin; then rebuild.
            rebuild = x_build is None or 2.0 * verlet_drift(x, x_build, h, h_build) >= skin
            if rebuild:
                h_max = float(h.max())
                reach = SUPPORT * h_max + skin
                # Store particles in cell order, so that neighbours sit close in memory; the
                # cells are those of the list below (particles and their wall images), which
                # lets the neighbour search skip every earlier cell's particles.
                images = x[mirror_sources(x, reach)] * np.array([1.0, 1.0, -1.0])
                order = build_cells(np.concatenate((x, images)), reach)[3]
                perm = order[order < n]
                x, v_half, m, rho, e, h, alpha, balsara, acc = (a[perm] for a in
                                                                (x, v_half, m, rho, e, h, alpha, balsara, acc))
                particle_id = particle_id[perm]
                position_of[particle_id] = np.arange(n)
                src = mirror_sources(x, reach)
                x_build, h_build = x.copy(), h.copy()
                n_builds += 1
            pressure_and_sound_speed(rho, e, eos, p, c)
            # Velocities at t^n for the forces, predicted with the previous acceleration.
            v_pred = v_half + 0.5 * dt_prev * acc
            xg, vg, mg, rhog, pg, cg, hg = with_ghosts(src, x, v_pred, m, rho, p, c, h)
            if rebuild:
                start = index = None   # free the old list before the new one is built
                origin, dims, cell_start, order = build_cells(xg, reach)
                start, index = neighbour_list(xg, hg + 0.5 * skin, n, reach, origin, dims, cell_start, order,
                                              expected_pairs)
                expected_pairs = len(index)
            if use_summation:
                rho = summation_density(xg, mg, hg, n, start, index, kid, n_chunks)
                pressure_and_sound_speed(rho, e, eos, p, c)
                xg, vg, mg, rhog, pg, cg, hg = with_ghosts(src, x, v_pred, m, rho, p, c, h)
            # β scales with α so that the pair keeps the ratio av_beta/av_alpha; the limiter
            # scales both.
            beta = alpha * (beta_max / alpha_max) if alpha_max > 0 else np.full(n, beta_max)
            alpha_used = alpha * balsara if limiter else alpha
            beta_used = beta * balsara if limiter else beta
            alpha_g = np.concatenate((alpha_used, alpha_used[src]))
            beta_g = np.concatenate((beta_used, beta_used[src]))
            acc, wall_az, mu_max = momentum_rate(xg, vg, mg, rhog, pg, cg, hg, n, start, index,
                                                 kid, alpha_g, beta_g, eta2, viscosity, n_chunks, wall_pulls)
            v_now = v_half + 0.5 * dt_prev * acc

            snap_now = times.snapshot_due(t)
            last = times.finished(t)
            kinetic, internal = kinetic_and_internal_energy(m, v_now, e)
            if energy0 is None:
                energy0 = kinetic + internal
            if step % every == 0 or snap_now or last:
                # The connected body is a union over every pair: refreshed every body_every steps.
                if body is None or step % body_every == 0 or snap_now or last:
                    body = connected_body(x, h, m, start, index, SUPPORT)
                # The wall's force: its images' push, plus the last step's stops (as the FEM's).
                writer.add_history(_history_row(t, x, v_now, p, rho, probe_table, position_of,
                                                kinetic, internal, contact_energy,
                                                float((m * wall_az).sum()) + wall_stop_force, body))
            if snap_now:
                # Snapshots list particles in layout order, whatever the storage order.
                k = position_of
                writer.add_snapshot(t, x[k], {"pressure": p[k], "density": rho[k], "velocity": v_now[k],
                                              "h": h[k], "mass": m[k], "internal_energy": e[k],
                                              "av_alpha": alpha_used[k], "particle_id": particle_id[k]})
                times.snapshot_taken()
            bad = _diagnose(x, v_now, rho, e, h, h0, t, particle_id)
            if bad:
                raise BlowUp(bad)
            check_energy_drift(kinetic + internal + contact_energy, energy0, max_energy_error, "sph.max_energy_error", t,
                               lambda: _largest_energy_particle(x, v_now, rho, e, h, particle_id))
            if last:
                break

            dt = dt_scale * cfl_time_step(h, c, mu_max, acc, courant, alpha_used, beta_used)
            if not (dt > 0.0 and math.isfinite(dt)):
                raise BlowUp(f"time step {dt!r} at t = {t:.6g} us, step {step}")
            dt, t_next = times.step(t, dt)
            v_half += 0.5 * (dt_prev + dt) * acc
            removed, impulse = stop_at_wall(x, v_half, m, dt)
            contact_energy += removed
            wall_stop_force = impulse / (0.5 * (dt_prev + dt))
            vg = mirrored_velocity(src, v_half, vg)
            rho_dot, rho_dot_wall, heating, curl = continuity_and_heating_rates(
                xg, vg, mg, rhog, cg, hg, n, start, index, kid, alpha_g, beta_g, eta2, viscosity, n_chunks,
                limiter)
            # The wall only pushes (SPEC §4): a particle in tension is not held by it, so
            # its images change neither its density nor (energy_update) its energy.
            if not wall_pulls:
                rho_dot = unilateral_wall_rate(rho_dot, rho_dot_wall, p)
            if limiter:
                balsara = balsara_factor(rho, rho_dot, curl, c, h)
            if switch:
                alpha += dt * viscosity_switch_rate(alpha, alpha_min, alpha_max, case["sph.av_decay"],
                                                    h, c, rho, rho_dot)
                np.clip(alpha, alpha_min, alpha_max, out=alpha)
            if case["sph.variable_h"]:
                h += dt * smoothing_length_rate(h, rho, rho_dot)
            drift(x, v_half, dt)
            rho_new = rho + dt * rho_dot
            e = energy_update(e, rho, rho_new, p, rho_dot, heating, dt, eos)
            if not use_summation:
                rho = rho_new
            t = t_next
            step += 1
            dt_prev = dt
            dt_min, dt_max = min(dt_min, dt), max(dt_max, dt)
            advance(loop.bar, t, step, dt)
    status, message = loop.status, loop.message

    wall_s = time.perf_counter() - wall_start
    loop_s = time.perf_counter() - loop_start
    # The half list holds each real pair once and each real–ghost pair once.
    ghost_pairs = int(np.count_nonzero(index >= n))
    energy_now = kinetic + internal + contact_energy
    summary_extra = {
        "n_particles": n,
        "layout": layout.description,
        "spacing": layout.spacing,
        "h0": h0,
        # Throughput of the time loop (set-up, e.g. the Voronoi masses, excluded).
        "loop_s": loop_s,
        "particle_steps_per_s": n * (step - step0) / loop_s if loop_s > 0 else 0.0,
        "pairs_per_step": int(len(index)),
        "dt_min": dt_min if step else 0.0,
        "dt_max": dt_max,
        "mean_neighbours": float(2 * len(index) - ghost_pairs) / n,
        "n_chunks": n_chunks,
        "resumed_from_step": step0 if resume else None,
        "signal": loop.signal_name or None,
        "neighbour_builds": n_builds,
        "contact_energy": contact_energy,
        "energy_initial": energy0,
        "energy_final": energy_now,
        "energy_relative_error": (energy_now - energy0) / energy0 if energy0 else 0.0,
        "mass_total": float(m.sum()),
        "probes": {pp.name: {"index": pp.index, "r0": pp.r0, "z0": pp.z0, "ring_size": int(len(pp.ring))}
                   for pp in probes},
        "resolved_case": case.to_dict(),
    }
    if status == "complete":
        message = f"reached t_end = {t_end} us in {step} steps"
    writer.finish(status, message, t, step, wall_s, checkpoint_state=loop.checkpoint, **summary_extra)
    summary = dict(summary_extra, status=status, message=message, t_reached=t, steps=step, wall_s=wall_s)
    return summary


class ProbeTable:
    """The probes' particles as arrays, so a history row is a few gathers, not a loop."""

    def __init__(self, probes):
        self.names = [pp.name for pp in probes]
        self.index = np.array([pp.index for pp in probes], dtype=np.int64)
        self.r0 = np.array([pp.r0 for pp in probes])
        width = max((len(pp.ring) for pp in probes), default=1)
        self.ring = np.zeros((len(probes), width), dtype=np.int64)
        self.weight = np.zeros((len(probes), width))
        for k, pp in enumerate(probes):
            self.ring[k, :len(pp.ring)] = pp.ring
            self.weight[k, :len(pp.ring)] = 1.0 / len(pp.ring)
        self.columns = [f"{name}.{q}" for name in self.names for q in PROBE_QUANTITIES]
        self.ring_columns = [f"{name}.ring.{q}" for name in self.names for q in PROBE_QUANTITIES]


@njit(cache=True)
def body_extent(x):
    """(largest distance from the axis, largest height) of the particles: the shape columns."""
    r2_max = 0.0
    z_max = -math.inf
    for i in range(x.shape[0]):
        r2_max = max(r2_max, x[i, 0] * x[i, 0] + x[i, 1] * x[i, 1])
        z_max = max(z_max, x[i, 2])
    return math.sqrt(r2_max), z_max


@njit(cache=True)
def _root(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]   # path halving
        i = parent[i]
    return i


@njit(cache=True)
def connected_body(x, h, m, start, index, support):
    """The body still connected to the axis (SPEC §5 shape measures that spray does not
    decide): particles joined when they are within each other's kernel support (r < support·h̄),
    the component holding the particles near the axis (r < h). Returns (its largest r, its
    largest z, the mass fraction outside it)."""
    n = m.shape[0]
    parent = np.arange(n)
    for i in range(n):
        for s in range(start[i], start[i + 1]):
            j = index[s]
            if j >= n:
                continue                      # wall images join nothing
            dx = x[i, 0] - x[j, 0]
            dy = x[i, 1] - x[j, 1]
            dz = x[i, 2] - x[j, 2]
            reach = 0.5 * support * (h[i] + h[j])
            if dx * dx + dy * dy + dz * dz < reach * reach:
                a, b = _root(parent, i), _root(parent, j)
                if a != b:
                    parent[max(a, b)] = min(a, b)
    axis = -1
    for i in range(n):
        if x[i, 0] * x[i, 0] + x[i, 1] * x[i, 1] < h[i] * h[i]:
            if axis < 0:
                axis = _root(parent, i)
            else:
                a = _root(parent, i)
                if a != axis:
                    parent[max(a, axis)] = min(a, axis)
                    axis = min(a, axis)
    if axis < 0:
        return 0.0, 0.0, 1.0
    axis = _root(parent, axis)
    r_max = 0.0
    z_max = 0.0
    inside = 0.0
    total = 0.0
    for i in range(n):
        total += m[i]
        if _root(parent, i) == axis:
            inside += m[i]
            r_max = max(r_max, math.sqrt(x[i, 0] * x[i, 0] + x[i, 1] * x[i, 1]))
            z_max = max(z_max, x[i, 2])
    return r_max, z_max, 1.0 - inside / total


@njit(cache=True)
def probe_values(x, v, p, rho, point, ring, weight, r0):
    """Per probe, the PROBE_QUANTITIES (p, ρ, u_r, v_r, v_z) of its particle, then their
    ring means: two (n_probes, 5) arrays. `point` and `ring` are storage positions."""
    n_probes = point.shape[0]
    at_point = np.empty((n_probes, 5))
    ring_mean = np.zeros((n_probes, 5))
    for k in range(n_probes):
        for s in range(-1, ring.shape[1]):
            i = point[k] if s < 0 else ring[k, s]
            r = math.sqrt(x[i, 0] * x[i, 0] + x[i, 1] * x[i, 1])
            vr = (x[i, 0] * v[i, 0] + x[i, 1] * v[i, 1]) / r if r > 0.0 else 0.0
            if s < 0:
                at_point[k, 0] = p[i]
                at_point[k, 1] = rho[i]
                at_point[k, 2] = r - r0[k]
                at_point[k, 3] = vr
                at_point[k, 4] = v[i, 2]
            else:
                w = weight[k, s]
                ring_mean[k, 0] += w * p[i]
                ring_mean[k, 1] += w * rho[i]
                ring_mean[k, 2] += w * r
                ring_mean[k, 3] += w * vr
                ring_mean[k, 4] += w * v[i, 2]
        ring_mean[k, 2] -= r0[k]
    return at_point, ring_mean


def _history_row(t, x, v, p, rho, table: ProbeTable, position_of, kinetic, internal, contact, wall_force, body):
    # The probes' particles in one compiled pass; the shape in another.
    point, ring_mean = probe_values(x, v, p, rho, position_of[table.index], position_of[table.ring],
                                    table.weight, table.r0)
    point, ring_mean = point.ravel(), ring_mean.ravel()
    radius, height = body_extent(x)
    row = {"t": t}
    row.update(zip(table.columns, point.tolist()))
    row.update(zip(table.ring_columns, ring_mean.tolist()))
    row["energy.kinetic"] = kinetic
    row["energy.internal"] = internal
    row["energy.contact"] = contact
    row["energy.total"] = kinetic + internal + contact
    row["wall.force"] = wall_force
    row["shape.radius"] = radius
    row["shape.height"] = height
    row["shape.radius_body"], row["shape.height_body"], row["shape.detached_mass"] = body
    return row
