"""The r–z SPH run (sph.geometry = "axisymmetric", design §4.8): the step of sph/run.py
with the rates of sph/axisymmetric.py, images across the axis as well as the wall, and the
particles' r–z areas as state. Same record, same driver (impact/driver.py).

One step, from t^n (x^n, v^{n−1/2}, ρ^n, e^n, h^n, A^n):
  1. EOS: p^n, c^n from ρ^n, e^n (impact.eos);
  2. axis and wall images and the neighbour list at x^n;
  3. a^n from the momentum equation (a particle on the axis keeps a_r = 0); v^n for the
     records; history/snapshot at t^n;
  4. Δt^{n+1/2} by CFL; v^{n+1/2} by the central difference, the wall's stops;
  5. ρ̇, Ȧ, ė, ḣ from v^{n+1/2}; x, ρ, A, e, h advance to t^{n+1}.
"""
from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from impact.case import Case, CaseError
from impact.eos import pressure_and_sound_speed
from impact.interrupt import BlowUp
from impact.reading import StateField
from impact.schedule import OutputTimes

from .axisymmetric import (area_rate, hold_axis, image_sources, reflected, rz_continuity_and_heating_rates,
                           rz_momentum_rate, rz_renormalised_density_gradient, rz_smoothing_length_rate, with_images)
from .body import connected_body
from .diagnose import diagnose, ring_reference_h
from .integrate import kicked
from .kernels import SUPPORT
from .layout import build_rz_layout
from .neighbours import build_cells, neighbour_list
from .particle_run import PER_PARTICLE, Dissipation, ParticleRun, reorder_if_due, snapshot_fields
from .probes import ProbeTable, history_row
from .settings import Settings
from .state import (ARRAY, INT, State, check_checkpoint, checkpoint_table, read_checkpoint_fields,
                    write_checkpoint_fields)
from .tracers import interpolate_at_tracers, tracer_candidates

@dataclasses.dataclass
class RZState(State):
    """State (sph/state.py) and the particles' r–z areas, with the images' kinds and how
    many are the axis's (their list fixes the order of the sums, so it is checkpointed)."""
    area: np.ndarray = None
    kind: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    n_axis: int = 0
    ring_radius0: np.ndarray = None   # r̃ of each ring at t = 0, in layout order (from the layout, not checkpointed)

    @classmethod
    def from_checkpoint(cls, st) -> "RZState":
        return cls(**read_checkpoint_fields(st, rz_checkpoint_table))

    def checkpoint(self, times: OutputTimes) -> dict:
        return write_checkpoint_fields(self, times, rz_checkpoint_table)


def rz_checkpoint_table(n: int = 0, n_tracers: int = 0, n_src: int = 0) -> dict:
    """The 3D run's checkpoint table (sph/state.py) and the areas, the image kinds and the
    axis images' count."""
    return {**checkpoint_table(n, n_tracers, n_src), "area": (ARRAY, StateField("f", (n,))),
            "kind": (ARRAY, StateField("i", (n_src,), 0, 3)), "n_axis": (INT, StateField("i", (), 0, n_src + 1))}


def check_rz_checkpoint(n: int, n_tracers: int, st: dict, where):
    """RecordError unless `st` is a checkpoint of an r–z run of `n` particles (rz_checkpoint_table)."""
    check_checkpoint(n, n_tracers, st, where, table=rz_checkpoint_table)


def rz_mass_radius(m, rho, area):
    """r̃ = m/(2πρA), each ring's mean radius (sph/axisymmetric.py)."""
    return m / (2.0 * np.pi * rho * area)


def _with_axis_and_wall_images(x, reach):
    """The particles and their images across the axis and the wall (sph/axisymmetric.py)."""
    src, kind, _ = image_sources(x, reach)
    return reflected(src, kind, x, np.empty((x.shape[0] + src.shape[0], 3)))


def rebuild_rz_neighbours_if_due(s: RZState, cfg: Settings):
    """The Verlet rule (particle_run.reorder_if_due, the areas re-sorted too), then the
    images of the new order."""
    rebuild, reach = reorder_if_due(s, cfg, _with_axis_and_wall_images, PER_PARTICLE + ("area",))
    if rebuild:
        s.src, s.kind, s.n_axis = image_sources(s.x, reach)
    return rebuild, reach


class AxisImages(NamedTuple):
    """The rings followed by their axis and wall images (sph/axisymmetric.py), as the r–z pair
    kernels take them; the wall's acceleration; and the weights the tracers interpolate with."""
    x: np.ndarray
    v: np.ndarray
    area: np.ndarray
    r_mass: np.ndarray
    rho: np.ndarray
    p: np.ndarray
    c: np.ndarray
    h: np.ndarray
    wall_az: np.ndarray
    weights: np.ndarray


def _acceleration(s: RZState, cfg: Settings, p, c):
    """Steps 1–3: EOS, images and neighbour list at x^n, a^n (with v^n predicted)."""
    n = s.x.shape[0]
    rebuild, reach = rebuild_rz_neighbours_if_due(s, cfg)
    pressure_and_sound_speed(s.rho, s.e, cfg.eos, p, c)
    v_pred = kicked(s.v_half, s.acc, 0.5 * s.dt_prev, np.empty_like(s.v_half))
    r_mass = rz_mass_radius(s.m, s.rho, s.area)
    beta = s.alpha * (cfg.beta_max / cfg.alpha_max) if cfg.alpha_max > 0 else np.full(n, cfg.beta_max)
    alpha_used = s.alpha * s.balsara if cfg.limiter else s.alpha
    beta_used = beta * s.balsara if cfg.limiter else beta
    xg, vg, ag, rmg, rhog, pg, cg, hg, alpha_g, beta_g = with_images(
        s.src, s.kind, s.x, v_pred, (s.area, r_mass, s.rho, p, c, s.h, alpha_used, beta_used))
    if rebuild:
        s.start = s.index = None
        origin, dims, cell_start, order = build_cells(xg, reach)
        s.start, s.index = neighbour_list(xg, hg + 0.5 * cfg.skin, n, reach, origin, dims, cell_start, order,
                                          s.expected_pairs)
        s.expected_pairs = len(s.index)
        s.tracer_start, s.tracer_index = tracer_candidates(s.tracer_x, xg, reach)
    acc, wall_az, mu_max = rz_momentum_rate(xg, vg, ag, rmg, rhog, pg, cg, hg, alpha_g, beta_g, n, s.n_axis, s.start,
                                              s.index, cfg.pair_scheme(s.n_chunks))
    if cfg.radial_fixed:
        acc[:, 0] = 0.0
    s.acc = acc
    weights = _interpolation_weights(ag, rhog, hg)
    return (AxisImages(xg, vg, ag, rmg, rhog, pg, cg, hg, wall_az, weights),
            Dissipation(alpha_used, beta_used, alpha_g, beta_g), mu_max)


def _interpolation_weights(area, rho, h):
    """The masses to hand interpolate_at_tracers so that its m/ρ·W(3D) is A·W(2D) up to one
    constant, which the Shepard normalisation cancels: A·ρ·h (W3D/W2D ∝ 1/h)."""
    return area * rho * h


def record_row(s: RZState, cfg: Settings, probe_table, images, v_now, fresh: bool) -> dict:
    """As sph/run.py's: the history row at t^n, with the axis images' reflected velocities."""
    xg, vg, ag, rmg, rhog, pg, cg, hg, wall_az, weights = images
    if s.body is None or s.step % cfg.body_every == 0 or fresh:
        s.body = connected_body(s.x, s.h, s.m, s.start, s.index, SUPPORT)
    at_tracers = interpolate_at_tracers(s.tracer_x, s.tracer_start, s.tracer_index, xg,
                                        reflected(s.src, s.kind, v_now, np.empty_like(vg)),
                                        weights, rhog, pg, hg, cfg.kernel_id)
    return history_row(s.t, s.x, v_now, s.m, s.tracer_x, at_tracers, probe_table, s.kinetic, s.internal,
                       s.contact_energy, float((s.m * wall_az).sum()) + s.wall_stop_force, s.body,
                       s.position_of)


def meridian_snapshot(s: RZState, p, alpha_used, v_now) -> dict:
    """The snapshot at t^n in the meridian plane as every snapshot has it (design §3): points
    (r, 0, z), velocity (v_r, 0, v_z), the 3D SPH's and the FEM's axes; and each ring's area."""
    zero = np.zeros(len(s.x))
    return snapshot_fields(s, p, alpha_used, v_now, points=np.column_stack([s.x[:, 0], zero, s.x[:, 2]]),
                           velocity=np.column_stack([v_now[:, 0], zero, v_now[:, 2]]), extra={"area": s.area})


def check_rz_state(s: RZState, cfg: Settings, images, v_now):
    """BlowUp naming the first unsound ring at t^n: sph/diagnose.py's checks against the
    ring's reference h, and a ring across the axis or of no area."""
    rmg = images.r_mass
    h_ref = ring_reference_h(cfg.h0, s.ring_radius0, s.particle_id, rmg)
    bad = diagnose(s.x, v_now, s.rho, s.e, s.h, h_ref, s.t, s.particle_id, "h0·√(r̃0/r̃)") or _crossed_axis(s, s.t)
    if bad:
        raise BlowUp(bad)


def _crossed_axis(s: RZState, t):
    """A particle at r < 0 (the axis images failed to hold it), or a non-positive area, as words."""
    if s.x[:, 0].min() >= 0.0 and s.area.min() > 0.0:     # (a NaN fails the second; NaN positions are diagnose's)
        return None
    bad = np.flatnonzero(s.x[:, 0] < 0.0)
    if bad.size:
        i = int(bad[0])
        return f"particle {s.particle_id[i]} crossed the axis at t = {t:.6g} us: r = {s.x[i, 0]:.6g} cm"
    bad = np.flatnonzero(~(s.area > 0.0))
    if bad.size:
        i = int(bad[0])
        return f"particle {s.particle_id[i]} has area {s.area[i]!r} cm^2 at t = {t:.6g} us"
    return None


class Meridian:
    """The r–z rings' part of the step (sph/step.py: Geometry, design §4.8): the axis held,
    images across the axis and the wall, the tracers' area weights, the r–z continuity with its
    hoop rate, and the area and h rates."""

    def hold(self, s, cfg):
        hold_axis(s.x, s.v_half)
        if cfg.radial_fixed:
            s.v_half[:, 0] = 0.0

    def image_velocity(self, s, v, out):
        return reflected(s.src, s.kind, v, out)

    def tracer_masses(self, images):
        return images.weights

    def density_gradient(self, s, cfg, images):
        # δ-SPH: the plane's renormalised ∇ρ, reflected onto the images.
        n = s.x.shape[0]
        return reflected(s.src, s.kind, rz_renormalised_density_gradient(images.x, images.area, images.rho, images.h, n,
                                                                         s.start, s.index, cfg.kernel_id, s.n_chunks),
                         np.empty_like(images.v))

    def continuity(self, s, cfg, images, v_images, dissipation, grad_rho):
        rho_dot, rho_dot_wall, hoop, heating, curl, diffusion = rz_continuity_and_heating_rates(
            images.x, v_images, images.area, images.r_mass, images.rho, images.p, images.c, images.h,
            dissipation.alpha_images, dissipation.beta_images, s.x.shape[0], s.n_axis, s.start, s.index,
            cfg.pair_scheme(s.n_chunks), grad_rho)
        return rho_dot, rho_dot_wall, heating, curl, diffusion, hoop

    def shape_rates(self, s, cfg, rho_rate, hoop):
        # As in 3D: the diffusion moves density, and the area with it, so ρ·A·r̃ stays m.
        area_dot = area_rate(s.area, s.rho, rho_rate, hoop)
        h_dot = rz_smoothing_length_rate(s.h, s.area, area_dot) if cfg.variable_h else None
        return h_dot, area_dot


MERIDIAN = Meridian()


class SPHRZRun(ParticleRun):
    """The r–z SPH's part of a run: SPHRun with the r–z layout, state and step."""

    def __init__(self, case: Case):
        if case["sph.formulation"] != "corrected":
            raise CaseError(f"{case.source}: key 'sph.formulation' has value {case['sph.formulation']!r}, which "
                            f"sph.geometry = 'axisymmetric' does not offer (the paper printed a 3D scheme); "
                            f"allowed there: 'corrected'")
        if case["sph.density"] != "continuity":   # (sph.uniaxial_strain is refused in 3D by SPHRun)
            raise CaseError(f"{case.source}: key 'sph.density' has value {case['sph.density']!r}, which "
                            f"sph.geometry = 'axisymmetric' does not offer (a summed density ρ = Σ m W/(2πr) "
                            f"is singular on the axis); allowed there: 'continuity'")
        self.case = case
        self.layout = build_rz_layout(case)
        self.h0 = case["sph.h_factor"] * self.layout.spacing
        self.cfg = Settings.of(case, self.h0)
        n = self.layout.n
        self.p, self.c = np.empty(n), np.empty(n)
        self.probe_table = ProbeTable(case.probes, case.radius, case.rho0, self.layout.position, axisymmetric=True)
        self.n_tracers = int(self.probe_table.first[-1])
        self.s = None

    def check_checkpoint(self, st, where):
        check_rz_checkpoint(self.layout.n, self.n_tracers, st, where)

    def start(self):
        base = State.initial(self.case, self.layout, self.h0, self.cfg.alpha_max, ring_tracers=1)
        fields = {f.name: getattr(base, f.name) for f in dataclasses.fields(State)}
        self.s = RZState(**fields, area=self.layout.area.copy(), ring_radius0=self._ring_radius0())

    def resume(self, st):
        self.s = RZState.from_checkpoint(st)
        self.s.ring_radius0 = self._ring_radius0()

    def _ring_radius0(self):
        return rz_mass_radius(self.layout.mass, self.case.rho0, self.layout.area)

    accelerate = staticmethod(_acceleration)       # steps 1–3, in r–z
    geometry = MERIDIAN                            # steps 4–5 (sph/step.py)

    def history_row(self, fresh):
        return record_row(self.s, self.cfg, self.probe_table, self._images, self._v_now, fresh)

    def snapshot(self):
        return meridian_snapshot(self.s, self.p, self._dissipation.alpha, self._v_now)

    def check(self):
        check_rz_state(self.s, self.cfg, self._images, self._v_now)
        return None

    def summary(self, loop_s: float, wall_s: float, step0: int) -> dict:
        out = super().summary(loop_s, wall_s, step0)
        n = self.layout.n
        # The list holds each real pair once and each real–image pair once.
        image_pairs = int(np.count_nonzero(self.s.index >= n))
        out["mean_neighbours"] = float(2 * len(self.s.index) - image_pairs) / n
        return out
