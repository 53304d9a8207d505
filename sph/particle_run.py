"""What the 3D and the r–z SPH runs share as the driver's SolverRun (impact/driver.py): the
clock, the checkpoint, the energy and the summary. Each subclass makes its layout, state and step."""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .diagnose import largest_energy_particle, step_setter
from .integrate import cfl_time_step, kicked, kinetic_and_internal_energy
from .kernels import SUPPORT
from .neighbours import build_cells, verlet_drift
from .step import advance

class Dissipation(NamedTuple):
    """The dissipation coefficients a step uses (after the limiter), for the particles and
    for their images."""
    alpha: np.ndarray
    beta: np.ndarray
    alpha_images: np.ndarray
    beta_images: np.ndarray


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


def stable_step(s, cfg, c, mu_max, alpha_used, beta_used):
    """Step 4's stable Δt^{n+1/2} (CFL, design §4), the first step's for the collapse check,
    and who sets it (named only when the driver's check_time_step fails)."""
    dt = cfl_time_step(s.h, c, mu_max, s.acc, cfg.courant, alpha_used, beta_used)
    if s.step == 0:
        s.dt_first = dt
    return dt, s.dt_first, lambda: step_setter(s.h, c, mu_max, s.acc, alpha_used, beta_used, s.x, s.particle_id)


def energies_at_top(s, v_now):
    """The kinetic and internal energies at t^n (the first step's are the initial total)."""
    s.kinetic, s.internal = kinetic_and_internal_energy(s.m, v_now, s.e)
    if s.energy0 is None:
        s.energy0 = s.kinetic + s.internal


def snapshot_fields(s, p, alpha_used, v_now, points=None, velocity=None, extra=None) -> dict:
    """The snapshot at t^n: the particles in layout order, whatever the storage order
    (`points`/`velocity` as the geometry writes them, by default the state's own)."""
    k = s.position_of
    data = {"pressure": p[k], "density": s.rho[k], "velocity": (v_now if velocity is None else velocity)[k],
            "h": s.h[k], "mass": s.m[k], "internal_energy": s.e[k], "av_alpha": alpha_used[k],
            "particle_id": s.particle_id[k], **({name: a[k] for name, a in (extra or {}).items()})}
    return {"points": (s.x if points is None else points)[k], "point_data": data}


def energy_balance(s, cfg, v_now) -> tuple:
    """check_energy_drift's arguments at t^n (design §10)."""
    return (s.kinetic + s.internal + s.contact_energy, s.energy0, cfg.max_energy_error, "sph.max_energy_error", s.t,
            lambda: largest_energy_particle(s.x, v_now, s.rho, s.e, s.h, s.particle_id))


class ParticleRun:
    """An SPH run's part of the driver's interface, given `layout`, `h0`, `probe_table`, the
    state `s`, `accelerate` (steps 1–3) and `geometry` (sph/step.py) of a subclass."""

    t = property(lambda self: self.s.t)
    step_count = property(lambda self: self.s.step)
    dt_prev = property(lambda self: self.s.dt_prev)
    history_every = property(lambda self: self.cfg.history_every)

    # The step (impact/driver.py: one_step): steps 1–3 by the subclass's `accelerate` (its
    # images, dissipation coefficients and largest |μ|), 4–5 by sph/step.py with its `geometry`.
    def top(self):
        # (No BLAS in this loop: OpenBLAS threads spin after each call and take the cores the
        # Numba kernels need.)
        s = self.s
        self._images, self._dissipation, self._mu_max = self.accelerate(s, self.cfg, self.p, self.c)
        self._v_now = kicked(s.v_half, s.acc, 0.5 * s.dt_prev, np.empty_like(s.v_half))
        energies_at_top(s, self._v_now)
        return None

    def energy_balance(self):
        return energy_balance(self.s, self.cfg, self._v_now)

    def stable_step(self):
        d = self._dissipation
        return stable_step(self.s, self.cfg, self.c, self._mu_max, d.alpha, d.beta)

    def advance(self, dt, t_next):
        advance(self.geometry, self.s, self.cfg, self.p, self.c, dt, t_next, self._images, self._dissipation)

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

    def layer_summary(self) -> dict:
        return self.probe_table.layer_summary()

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
