"""What the 3D and the r–z SPH runs share as the driver's SolverRun (impact/driver.py): the
clock, the checkpoint, the energy and the summary. Each subclass makes its layout, state and step."""
from __future__ import annotations

import numpy as np

from impact.interrupt import check_time_step

from .diagnose import step_setter
from .integrate import cfl_time_step
from .kernels import SUPPORT
from .neighbours import build_cells, verlet_drift
from .rates import balsara_factor, viscosity_switch_rate

# The per-particle arrays of State that follow a particle when the storage is re-sorted.
PER_PARTICLE = ("x", "v_half", "m", "rho", "e", "h", "alpha", "balsara", "acc", "particle_id")


def reorder_if_due(s, cfg, with_images, per_particle=PER_PARTICLE):
    """Verlet list: pairs within h_I + h_J + skin at the last build stay complete while
    2(largest displacement + largest growth of h) < skin; else re-sort the particles in cell
    order (neighbours close in memory) and note that the list must be rebuilt. The cells are
    those of the list (particles and their images, `with_images(x, reach)`), which lets the
    neighbour search skip every earlier cell's particles. (A Z-order curve over finer cells
    made the momentum pass 1.2x faster on its own data, but the whole time loop 10-14 %
    slower, at 1472 and 93k particles; the search cannot skip on that order.) The caller
    makes the images of the new order. Returns (rebuild, reach)."""
    rebuild = s.x_build is None or 2.0 * verlet_drift(s.x, s.x_build, s.h, s.h_build) >= cfg.skin
    if not rebuild:
        return False, None
    reach = SUPPORT * float(s.h.max()) + cfg.skin
    order = build_cells(with_images(s.x, reach), reach)[3]
    perm = order[order < s.x.shape[0]]
    for name in per_particle:
        setattr(s, name, getattr(s, name)[perm])
    s.position_of = np.empty_like(s.position_of)
    s.position_of[s.particle_id] = np.arange(s.x.shape[0])
    s.x_build, s.h_build = s.x.copy(), s.h.copy()
    s.n_builds += 1
    return True, reach


def next_time_step(s, cfg, c, mu_max, alpha_used, beta_used, times, shaped_by_end):
    """Step 4's Δt^{n+1/2} (CFL, design §4), checked against collapse, cut to the end time
    (`shaped_by_end()` told when it is); returns (Δt, t^{n+1})."""
    dt = cfl_time_step(s.h, c, mu_max, s.acc, cfg.courant, alpha_used, beta_used)
    if s.step == 0:
        s.dt_first = dt
    check_time_step(dt, s.dt_first, s.t, times.t_end, s.step, cfg.min_dt_ratio, cfg.max_steps, "sph",
                    lambda: step_setter(s.h, c, mu_max, s.acc, alpha_used, beta_used, s.x, s.particle_id))
    dt, t_next = times.step(s.t, dt)
    if times.shaped_by_end and shaped_by_end is not None:
        shaped_by_end()
    return dt, t_next


def update_dissipation(s, cfg, rho_dot, curl, c, dt):
    """Balsara's limiter from this step's rates and the Morris–Monaghan α, when the case asks."""
    if cfg.limiter:
        s.balsara = balsara_factor(s.rho, rho_dot, curl, c, s.h)
    if cfg.switch:
        s.alpha += dt * viscosity_switch_rate(s.alpha, cfg.alpha_min, cfg.alpha_max, cfg.av_decay, s.h, c, s.rho,
                                              rho_dot)
        np.clip(s.alpha, cfg.alpha_min, cfg.alpha_max, out=s.alpha)


class ParticleRun:
    """An SPH run's part of the driver's interface, given `layout`, `h0`, `probe_table` and
    the state `s` of a subclass."""

    t = property(lambda self: self.s.t)
    step_count = property(lambda self: self.s.step)
    dt_prev = property(lambda self: self.s.dt_prev)

    def whole(self) -> bool:
        # No checkpoint before the first neighbour list.
        return self.s.x_build is not None

    def checkpoint(self, times):
        return self.s.checkpoint(times)

    def energy(self):
        s = self.s
        return s.kinetic + s.internal + s.contact_energy, s.energy0

    def probes_summary(self) -> dict:
        return self.probe_table.summary()

    def summary(self, loop_s: float, wall_s: float, step0: int) -> dict:
        s, n = self.s, self.layout.n
        # The half list holds each real pair once and each real–ghost pair once.
        ghost_pairs = int(np.count_nonzero(s.index >= n))
        return {
            "n_particles": n,
            "layout": self.layout.description,
            "geometry": self.case["sph.geometry"],
            "spacing": self.layout.spacing,
            "h0": self.h0,
            # Throughput of the time loop (set-up, e.g. the Voronoi masses, excluded).
            "loop_s": loop_s,
            "particle_steps_per_s": n * (s.step - step0) / loop_s if loop_s > 0 else 0.0,
            "pairs_per_step": int(len(s.index)),
            "dt_min": s.dt_min if s.step else 0.0,
            "dt_max": s.dt_max,
            "mean_neighbours": float(2 * len(s.index) - ghost_pairs) / n,
            "n_chunks": s.n_chunks,
            "neighbour_builds": s.n_builds,
            "contact_energy": s.contact_energy,
            "mass_total": float(s.m.sum()),
        }
