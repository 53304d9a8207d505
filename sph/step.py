"""One SPH step for both geometries (design §4, §4.8): steps 4–5 from t^n to t^{n+1}, written
once, with what differs between the 3D and the r–z method asked of a geometry object
(`Geometry`: sph/run.py's `ThreeD`, sph/rz_run.py's `Meridian`).

  4. v^{n+1/2} by the central difference, the geometry's constraints (the r–z axis) and the
     wall's stops; the images' velocities; the tracers' velocity at x^n;
  5. ρ̇, ė (and the r–z hoop rate) from v^{n+1/2}, the wall's unilateral rule, the limiter and
     the switch, ḣ (and the r–z area rate), then x, the tracers, ρ, e, h (and A) to t^{n+1}.
"""
from __future__ import annotations

from typing import Protocol

import numpy as np

from .integrate import energy_update, kicked
from .particle_rates import balsara_factor, viscosity_switch_rate
from .rates import NO_GRADIENT
from .tracers import advance_tracers, interpolate_at_tracers
from .wall import drift, stop_at_wall, unilateral_wall_rate


class Geometry(Protocol):
    """What steps 4–5 ask of a geometry, from the state `s`, the settings `cfg` and the
    particles with their images (`images`, the geometry's own named tuple)."""

    def hold(self, s, cfg) -> None:
        """Constrain v^{n+1/2} in place before the wall's stops (the r–z axis)."""

    def image_velocity(self, s, v, out) -> np.ndarray:
        """The images' velocities from the particles' `v`, written over `out`."""

    def tracer_masses(self, images) -> np.ndarray:
        """The masses the tracers' interpolation weights the particles with."""

    def density_gradient(self, s, cfg, images) -> np.ndarray:
        """δ-SPH's renormalised ∇ρ of the particles and their images."""

    def continuity(self, s, cfg, images, v_images, dissipation, grad_rho) -> tuple:
        """(ρ̇, the wall images' share of ρ̇, heating, curl, diffusion, the hoop rate or None)."""

    def shape_rates(self, s, cfg, rho_rate, hoop) -> tuple:
        """(ḣ or None where h is fixed, the area rate or None where there is no area)."""


def update_dissipation(s, cfg, rho_dot, curl, c, dt):
    """Balsara's limiter from this step's rates and the Morris–Monaghan α, when the case asks."""
    if cfg.limiter:
        s.balsara = balsara_factor(s.rho, rho_dot, curl, c, s.h)
    if cfg.switch:
        s.alpha += dt * viscosity_switch_rate(s.alpha, cfg.alpha_min, cfg.alpha_max, cfg.av_decay, s.h, c, s.rho,
                                              rho_dot)
        np.clip(s.alpha, cfg.alpha_min, cfg.alpha_max, out=s.alpha)


def advance(geometry: Geometry, s, cfg, p, c, dt: float, t_next: float, images, dissipation):
    """Steps 4–5 of the module docstring over the driver's Δt (design §3: impact/driver.py
    shortens it to land on the output times)."""
    kicked(s.v_half, s.acc, 0.5 * (s.dt_prev + dt), s.v_half)
    geometry.hold(s, cfg)
    removed, impulse = stop_at_wall(s.x, s.v_half, s.m, dt)
    s.contact_energy += removed
    s.wall_stop_force = impulse / (0.5 * (s.dt_prev + dt))
    v_images = geometry.image_velocity(s, s.v_half, images.v)
    # The tracers move with v^{n+1/2} interpolated at x^n, as the particles drift.
    tracer_v = interpolate_at_tracers(s.tracer_x, s.tracer_start, s.tracer_index, images.x, v_images,
                                      geometry.tracer_masses(images), images.rho, images.p, images.h, cfg.kernel_id)
    grad_rho = geometry.density_gradient(s, cfg, images) if cfg.delta > 0.0 else NO_GRADIENT
    rho_dot, rho_dot_wall, heating, curl, diffusion, hoop = geometry.continuity(s, cfg, images, v_images,
                                                                                  dissipation, grad_rho)
    # The wall only pushes (design §4): a particle in tension is not held by it, so its images
    # change neither its density nor (energy_update) its energy.
    if not cfg.wall_pulls:
        rho_dot = unilateral_wall_rate(rho_dot, rho_dot_wall, p)
    update_dissipation(s, cfg, rho_dot, curl, c, dt)
    # The density diffusion moves density (and an r–z area with it), not energy: ρ and h advance
    # with ρ̇ + D, the energy's work term takes ρ̇ alone, so Σ m(½v² + e) stays balanced by the
    # pressure's work (design §4.9).
    rho_rate = rho_dot + diffusion if cfg.diffuses else rho_dot
    h_dot, area_dot = geometry.shape_rates(s, cfg, rho_rate, hoop)
    if h_dot is not None:
        s.h += dt * h_dot
    drift(s.x, s.v_half, dt)
    advance_tracers(s.tracer_x, tracer_v, dt)
    rho_new = s.rho + dt * rho_rate
    s.e = energy_update(s.e, s.rho, rho_new, p, rho_dot, heating, dt, cfg.eos)
    if not cfg.use_summation:
        s.rho = rho_new
    if area_dot is not None:
        s.area = s.area + dt * area_dot
    s.t = t_next
    s.step += 1
    s.dt_prev = dt
    s.dt_min, s.dt_max = min(s.dt_min, dt), max(s.dt_max, dt)
