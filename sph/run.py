"""The SPH run: case → particles → time loop → run record (design §3, §4).

One step, from t^n (x^n, v^{n−1/2}, ρ^n, e^n, h^n):
  1. EOS: p^n, c^n from ρ^n, e^n (impact.eos);
  2. wall ghosts and the neighbour list at x^n;
  3. a^n from the momentum equation; v^n for the records; history/snapshot at t^n;
  4. Δt^{n+1/2} by CFL; v^{n+1/2} by the central difference;
  5. ρ̇, ė, ḣ from v^{n+1/2}; x, ρ, e, h advance to t^{n+1}.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from impact.case import Case, CaseError
from impact.driver import drive
from impact.eos import pressure_and_sound_speed
from impact.interrupt import BlowUp

from .body import connected_body
from .diagnose import diagnose
from .integrate import kicked
from .kernels import SUPPORT
from .layout import build_layout
from .neighbours import build_cells, neighbour_list
from .particle_run import Dissipation, ParticleRun, reorder_if_due, snapshot_fields
from .probes import ProbeTable, history_row
from .particle_rates import smoothing_length_rate
from .rates import continuity_and_heating_rates, momentum_rate, renormalised_density_gradient, summation_density
from .rz_run import SPHRZRun
from .settings import PRINTED_FORMULATIONS, Settings
from .state import State, check_checkpoint
from .tracers import interpolate_at_tracers, tracer_candidates
from .wall import mirror_sources, mirrored_velocity, with_ghosts


class WallImages(NamedTuple):
    """The particles followed by their wall images (sph/wall.py), as the pair kernels take them,
    and the wall's acceleration of each particle."""
    x: np.ndarray
    v: np.ndarray
    m: np.ndarray
    rho: np.ndarray
    p: np.ndarray
    c: np.ndarray
    h: np.ndarray
    wall_az: np.ndarray


def _with_wall_images(x, reach):
    """The particles and their wall images (sph/wall.py)."""
    return np.concatenate((x, x[mirror_sources(x, reach)] * np.array([1.0, 1.0, -1.0])))


def rebuild_neighbours_if_due(s: State, cfg: Settings):
    """The Verlet rule (particle_run.reorder_if_due), then the wall's images of the new order."""
    rebuild, reach = reorder_if_due(s, cfg, _with_wall_images)
    if rebuild:
        s.src = mirror_sources(s.x, reach)
    return rebuild, reach


def _acceleration(s: State, cfg: Settings, p, c):
    """Steps 1–3: p, c from the EOS; the wall images and the neighbour list at x^n (density
    by summation when the case asks); a^n from the momentum equation (design §3), with v^n
    predicted from the last acceleration. Returns the particles with their images (x, v, m,
    ρ, p, c, h and the ghost's wall acceleration), the dissipation coefficients used (α, β and
    the images' α, β) and the largest |μ| per particle."""
    n = s.x.shape[0]
    rebuild, reach = rebuild_neighbours_if_due(s, cfg)
    pressure_and_sound_speed(s.rho, s.e, cfg.eos, p, c)
    v_pred = kicked(s.v_half, s.acc, 0.5 * s.dt_prev, np.empty_like(s.v_half))
    xg, vg, mg, rhog, pg, cg, hg = with_ghosts(s.src, s.x, v_pred, s.m, s.rho, p, c, s.h)
    if rebuild:
        s.start = s.index = None   # free the old list before the new one is built
        origin, dims, cell_start, order = build_cells(xg, reach)
        s.start, s.index = neighbour_list(xg, hg + 0.5 * cfg.skin, n, reach, origin, dims, cell_start, order,
                                          s.expected_pairs)
        s.expected_pairs = len(s.index)
        s.tracer_start, s.tracer_index = tracer_candidates(s.tracer_x, xg, reach)
    if cfg.use_summation:
        s.rho = summation_density(xg, mg, hg, n, s.start, s.index, cfg.kernel_id, s.n_chunks)
        pressure_and_sound_speed(s.rho, s.e, cfg.eos, p, c)
        xg, vg, mg, rhog, pg, cg, hg = with_ghosts(s.src, s.x, v_pred, s.m, s.rho, p, c, s.h)
    # β scales with α so that the pair keeps the ratio av_beta/av_alpha; the limiter scales both.
    beta = s.alpha * (cfg.beta_max / cfg.alpha_max) if cfg.alpha_max > 0 else np.full(n, cfg.beta_max)
    alpha_used = s.alpha * s.balsara if cfg.limiter else s.alpha
    beta_used = beta * s.balsara if cfg.limiter else beta
    alpha_g = np.concatenate((alpha_used, alpha_used[s.src]))
    beta_g = np.concatenate((beta_used, beta_used[s.src]))
    s.acc, wall_az, mu_max = momentum_rate(xg, vg, mg, rhog, pg, cg, hg, alpha_g, beta_g, n, s.start, s.index,
                                           cfg.pair_scheme(s.n_chunks))
    return (WallImages(xg, vg, mg, rhog, pg, cg, hg, wall_az), Dissipation(alpha_used, beta_used, alpha_g, beta_g),
            mu_max)


def record_row(s: State, cfg: Settings, probe_table, ghosts, v_now, fresh: bool) -> dict:
    """The history row at t^n (sph/probes.py): the probes at their tracers, the energies, the
    wall's force and the body; the body is refreshed every body_every steps and when `fresh`."""
    xg, vg, mg, rhog, pg, cg, hg, wall_az = ghosts
    # The connected body is a union over every pair: refreshed every body_every steps.
    if s.body is None or s.step % cfg.body_every == 0 or fresh:
        s.body = connected_body(s.x, s.h, s.m, s.start, s.index, SUPPORT)
    # The probes at their tracers, from the state at t^n (v^n, its wall images mirrored).
    at_tracers = interpolate_at_tracers(s.tracer_x, s.tracer_start, s.tracer_index, xg,
                                        mirrored_velocity(s.src, v_now, np.empty_like(vg)), mg, rhog, pg, hg,
                                        cfg.kernel_id)
    # The wall's force: its images' push, plus the last step's stops (as the FEM's).
    return history_row(s.t, s.x, v_now, s.m, s.tracer_x, at_tracers, probe_table, s.kinetic, s.internal,
                       s.contact_energy, float((s.m * wall_az).sum()) + s.wall_stop_force, s.body,
                       s.position_of)


def check_state(s, cfg, v_now):
    """BlowUp naming the first unsound particle at t^n (sph/diagnose.py)."""
    bad = diagnose(s.x, v_now, s.rho, s.e, s.h, cfg.h0, s.t, s.particle_id)
    if bad:
        raise BlowUp(bad)


class ThreeD:
    """The 3D particles' part of the step (sph/step.py: Geometry): mirror images across the
    wall, the particles' masses, the 3D continuity and h rates."""

    def hold(self, s, cfg):
        pass

    def image_velocity(self, s, v, out):
        return mirrored_velocity(s.src, v, out)

    def tracer_masses(self, images):
        return images.m

    def density_gradient(self, s, cfg, images):
        # δ-SPH: the renormalised ∇ρ, mirrored onto the wall's images as a velocity is.
        n = s.x.shape[0]
        return mirrored_velocity(s.src, renormalised_density_gradient(images.x, images.m, images.rho, images.h, n,
                                                                      s.start, s.index, cfg.kernel_id, s.n_chunks),
                                 np.empty_like(images.v))

    def continuity(self, s, cfg, images, v_images, dissipation, grad_rho):
        rho_dot, rho_dot_wall, heating, curl, diffusion = continuity_and_heating_rates(
            images.x, v_images, images.m, images.rho, images.p, images.c, images.h, dissipation.alpha_images,
            dissipation.beta_images, s.x.shape[0], s.start, s.index, cfg.pair_scheme(s.n_chunks), grad_rho)
        return rho_dot, rho_dot_wall, heating, curl, diffusion, None

    def shape_rates(self, s, cfg, rho_rate, hoop):
        h_dot = smoothing_length_rate(s.h, s.rho, rho_rate, cfg.h_rate_dimension) if cfg.variable_h else None
        return h_dot, None


THREE_D = ThreeD()


def run(case: Case, out_dir, quiet: bool = False, resume: bool = False, checkpoint_every: int = 0,
        overwrite: bool = False) -> dict:
    """Run the SPH method on `case` and write the run record to `out_dir` (impact/driver.py).
    Returns the summary.

    `resume` continues the interrupted record in `out_dir` from its checkpoint; `overwrite`
    replaces a record there (without it, a record there is an error);
    `checkpoint_every` > 0 publishes a resumable record every that many steps.
    """
    solver_run = SPHRZRun if case["sph.geometry"] == "axisymmetric" else SPHRun
    return drive(case, out_dir, "sph", lambda: solver_run(case), quiet=quiet, resume=resume,
                 checkpoint_every=checkpoint_every, overwrite=overwrite)


class SPHRun(ParticleRun):
    """The SPH's part of a run (impact/driver.py: SolverRun): its layout, settings, work
    arrays and probes, and the State it steps."""

    def __init__(self, case: Case):
        if case["sph.uniaxial_strain"]:
            raise CaseError(f"{case.source}: key 'sph.uniaxial_strain' has value true, which only "
                            f"sph.geometry = 'axisymmetric' offers; allowed with sph.geometry = '3d': false")
        if case["sph.formulation"] in PRINTED_FORMULATIONS:
            # The paper printed its scheme for the quadratic kernel and the artificial viscosity.
            for key, want in (("sph.kernel", "quadratic"), ("sph.dissipation", "artificial_viscosity")):
                if case[key] != want:
                    raise CaseError(f"{case.source}: key {key!r} has value {case[key]!r}, which sph.formulation = "
                                    f"{case['sph.formulation']!r} does not take; allowed with it: {want!r}")
        self.case = case
        self.layout = build_layout(case)
        self.h0 = case["sph.h_factor"] * self.layout.spacing
        self.cfg = Settings.of(case, self.h0)
        n = self.layout.n
        self.p, self.c = np.empty(n), np.empty(n)
        self.probe_table = ProbeTable(case.probes, case.radius, case.rho0, self.layout.position)
        self.n_tracers = int(self.probe_table.first[-1])
        self.s: State | None = None

    def check_checkpoint(self, st, where):
        check_checkpoint(self.layout.n, self.n_tracers, st, where)

    def start(self):
        self.s = State.initial(self.case, self.layout, self.h0, self.cfg.alpha_max)

    def resume(self, st):
        self.s = State.from_checkpoint(st)

    accelerate = staticmethod(_acceleration)       # steps 1–3 (the module docstring)
    geometry = THREE_D                             # steps 4–5 (sph/step.py)

    def history_row(self, fresh):
        return record_row(self.s, self.cfg, self.probe_table, self._images, self._v_now, fresh)

    def snapshot(self):
        return snapshot_fields(self.s, self.p, self._dissipation.alpha, self._v_now)

    def check(self):
        check_state(self.s, self.cfg, self._v_now)
        return None
