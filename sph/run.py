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
import os
import sys
import time

import numpy as np

from impact.case import Case
from impact.eos import pressure_and_sound_speed
from impact.records import RunRecordWriter

from .integrate import cfl_time_step, clamp_to_target, energy_update
from .kernels import KERNEL_IDS, SUPPORT
from .layout import Layout, build_layout
from .neighbours import build_cells, neighbour_list
from .rates import (continuity_rate, heating_rate, momentum_rate, smoothing_length_rate,
                    summation_density, viscosity_switch_rate)
from .wall import mirror_sources, mirrored_velocity, with_ghosts

TIME_EPS = 1e-9  # µs; times closer than this are the same instant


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


def _radial(x, v):
    r = np.hypot(x[:, 0], x[:, 1])
    safe = np.where(r > 0.0, r, 1.0)
    vr = np.where(r > 0.0, (x[:, 0] * v[:, 0] + x[:, 1] * v[:, 1]) / safe, 0.0)
    return r, vr


class BlowUp(RuntimeError):
    pass


def _diagnose(x, v, rho, e, h, h0, t):
    """First particle in a non-physical state, as a sentence; None if all are sound."""
    checks = (
        (~np.isfinite(x).all(axis=1) | ~np.isfinite(v).all(axis=1) | ~np.isfinite(rho) | ~np.isfinite(e),
         "non-finite state"),
        (rho <= 0.0, "density <= 0"),
        ((h < 0.1 * h0) | (h > 10.0 * h0), f"h outside [0.1, 10] x h0 = {h0:.4g} cm"),
        (x[:, 2] < 0.0, "particle below the wall z = 0"),
    )
    for bad, what in checks:
        if bad.any():
            i = int(np.argmax(bad))
            return (f"{what} at t = {t:.6g} us: particle {i} at x = {x[i].tolist()}, v = {v[i].tolist()}, "
                    f"rho = {rho[i]:.6g}, e = {e[i]:.6g}, h = {h[i]:.6g}")
    return None


def _progress(t_end):
    if not sys.stderr.isatty() or os.environ.get("CI"):
        return None
    from tqdm import tqdm
    return tqdm(total=t_end, unit="us", desc="sph", file=sys.stderr,
                bar_format="{desc} {n:.3f}/{total:.1f} us |{bar}| {elapsed}<{remaining} {postfix}")


def run(case: Case, out_dir, quiet: bool = False) -> dict:
    """Run the SPH method on `case` and write the run record to `out_dir`. Returns the summary."""
    wall_start = time.perf_counter()
    layout = build_layout(case)
    n = layout.n
    kid = KERNEL_IDS[case["sph.kernel"]]
    alpha_max, beta_max, eta2 = case["sph.av_alpha"], case["sph.av_beta"], case["sph.av_eta2"]
    switch = case["sph.av_switch"] == "morris_monaghan"
    alpha_min = min(case["sph.av_alpha_min"], alpha_max)
    viscosity = case["material.viscosity"]
    eos = case.eos()
    rho0 = case.rho0
    t_end = case["sph.t_end"]
    courant = case["sph.courant"]
    every = case["sph.history_every"]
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
    p = np.empty(n)
    c = np.empty(n)
    probes = resolve_probes(case, layout)

    writer = RunRecordWriter(out_dir, "sph", case.name, case.hash("sph"))
    targets = sorted({tt for tt in case["sph.snapshots"]} | {t_end})
    pending_snaps = list(case["sph.snapshots"])
    t, step, dt_prev = 0.0, 0, 0.0
    acc = np.zeros((n, 3))
    status, message = "complete", ""
    energy0 = None
    dt_min, dt_max = math.inf, 0.0
    bar = None if quiet else _progress(t_end)
    try:
        while True:
            pressure_and_sound_speed(rho, e, eos, p, c)
            h_max = float(h.max())
            reach = SUPPORT * h_max
            src = mirror_sources(x, reach)
            # Velocities at t^n for the forces, predicted with the previous acceleration.
            v_pred = v_half + 0.5 * dt_prev * acc
            xg, vg, mg, rhog, pg, cg, hg = with_ghosts(src, x, v_pred, m, rho, p, c, h)
            origin, dims, cell_start, order = build_cells(xg, reach)
            start, index = neighbour_list(xg, hg, n, reach, origin, dims, cell_start, order)
            if use_summation:
                rho = summation_density(xg, mg, hg, n, start, index, kid)
                pressure_and_sound_speed(rho, e, eos, p, c)
                xg, vg, mg, rhog, pg, cg, hg = with_ghosts(src, x, v_pred, m, rho, p, c, h)
            # β scales with α so that the pair keeps the ratio av_beta/av_alpha.
            beta = alpha * (beta_max / alpha_max) if alpha_max > 0 else np.full(n, beta_max)
            alpha_g = np.concatenate((alpha, alpha[src]))
            beta_g = np.concatenate((beta, beta[src]))
            acc, wall_az, mu_max = momentum_rate(xg, vg, mg, rhog, pg, cg, hg, n, start, index,
                                                 kid, alpha_g, beta_g, eta2, viscosity)
            v_now = v_half + 0.5 * dt_prev * acc

            snap_now = bool(pending_snaps) and abs(pending_snaps[0] - t) < TIME_EPS
            last = t >= t_end - TIME_EPS
            kinetic = 0.5 * float(np.dot(m, np.einsum("ij,ij->i", v_now, v_now)))
            internal = float(np.dot(m, e))
            if energy0 is None:
                energy0 = kinetic + internal
            if step % every == 0 or snap_now or last:
                writer.add_history(_history_row(t, x, v_now, p, rho, probes, kinetic, internal,
                                                float(np.dot(m, wall_az))))
            if snap_now:
                writer.add_snapshot(t, x, {"pressure": p, "density": rho, "velocity": v_now, "h": h,
                                           "mass": m, "internal_energy": e, "av_alpha": alpha,
                                           "particle_id": np.arange(n, dtype=np.int64)})
                pending_snaps.pop(0)
            bad = _diagnose(x, v_now, rho, e, h, h0, t)
            if bad:
                raise BlowUp(bad)
            if last:
                break

            dt = cfl_time_step(h, c, mu_max, acc, courant, alpha, beta)
            if not (dt > 0.0 and math.isfinite(dt)):
                raise BlowUp(f"time step {dt!r} at t = {t:.6g} us, step {step}")
            target = next(tt for tt in targets if tt > t + TIME_EPS)
            dt = clamp_to_target(t, dt, target)
            v_half += 0.5 * (dt_prev + dt) * acc
            vg = mirrored_velocity(src, v_half, vg)
            rho_dot, rho_dot_wall = continuity_rate(xg, vg, mg, hg, n, start, index, kid)
            # The wall only pushes (SPEC §4): a particle in tension is not held by it, so
            # its images change neither its density nor (energy_update) its energy.
            rho_dot = np.where(p < 0.0, rho_dot - rho_dot_wall, rho_dot)
            heating = heating_rate(xg, vg, mg, rhog, cg, hg, n, start, index, kid,
                                   alpha_g, beta_g, eta2, viscosity)
            if switch:
                alpha += dt * viscosity_switch_rate(alpha, alpha_min, alpha_max, case["sph.av_decay"],
                                                    h, c, rho, rho_dot)
                np.clip(alpha, alpha_min, alpha_max, out=alpha)
            if case["sph.variable_h"]:
                h += dt * smoothing_length_rate(h, rho, rho_dot)
            x += dt * v_half
            rho_new = rho + dt * rho_dot
            e = energy_update(e, rho, rho_new, p, rho_dot, heating, dt, eos)
            if not use_summation:
                rho = rho_new
            t = target if abs(target - (t + dt)) < TIME_EPS else t + dt
            step += 1
            dt_prev = dt
            dt_min, dt_max = min(dt_min, dt), max(dt_max, dt)
            if bar is not None:
                bar.n = t
                bar.set_postfix_str(f"step {step} dt {dt:.2e} us", refresh=False)
                bar.update(0)
    except BlowUp as exc:
        status, message = "failed", str(exc)
    except KeyboardInterrupt:
        status, message = "interrupted", f"interrupted at t = {t:.6g} us, step {step}"
    finally:
        if bar is not None:
            bar.close()

    wall_s = time.perf_counter() - wall_start
    energy_now = kinetic + internal
    summary_extra = {
        "n_particles": n,
        "layout": layout.description,
        "spacing": layout.spacing,
        "h0": h0,
        "particle_steps_per_s": n * step / wall_s if wall_s > 0 else 0.0,
        "dt_min": dt_min if step else 0.0,
        "dt_max": dt_max,
        "mean_neighbours": float(len(index)) / n,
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
    writer.finish(status, message, t, step, wall_s, **summary_extra)
    summary = dict(summary_extra, status=status, message=message, t_reached=t, steps=step, wall_s=wall_s)
    return summary


def _history_row(t, x, v, p, rho, probes, kinetic, internal, wall_force):
    r, vr = _radial(x, v)
    row = {"t": t}
    for pp in probes:
        i = pp.index
        row[f"{pp.name}.p"] = p[i]
        row[f"{pp.name}.rho"] = rho[i]
        row[f"{pp.name}.ur"] = r[i] - pp.r0
        row[f"{pp.name}.vr"] = vr[i]
        row[f"{pp.name}.vz"] = v[i, 2]
    for pp in probes:
        ring = pp.ring
        row[f"{pp.name}.ring.p"] = p[ring].mean()
        row[f"{pp.name}.ring.rho"] = rho[ring].mean()
        row[f"{pp.name}.ring.ur"] = (r[ring] - pp.r0).mean()
        row[f"{pp.name}.ring.vr"] = vr[ring].mean()
        row[f"{pp.name}.ring.vz"] = v[ring, 2].mean()
    row["energy.kinetic"] = kinetic
    row["energy.internal"] = internal
    row["energy.total"] = kinetic + internal
    row["wall.force"] = wall_force
    row["shape.radius"] = float(r.max())
    row["shape.height"] = float(x[:, 2].max())
    return row
