"""The FEM run: case → r–z mesh → explicit central-difference loop → run record (design §5).

One step, from t^n (x^n, v^{n−1/2}, E^n per element):
  1. geometry at x^n (volume, ∂V/∂x, b, corner Jacobians: stop if one is ≤ 0);
  2. ρ = m_e/V, p from the shared EOS, rates and bulk viscosity q from v^n (predicted);
  3. nodal forces, a = f/M; history/snapshot at t^n; Δt = 0.9·min l/(Q + √(Q² + c²));
  4. v^{n+1/2} by the central difference, axis and wall constraints, x^{n+1};
  5. energy per element in closed form, dU = −(½(p^n + p^{n+1}) + q) dV + viscous work.
ALE mode rezones and remaps at the top of a step when the mesh degrades, and may erode an
element the rezone cannot save (rezone.py, over the remap of ale.py and remesh.py). The grid's
order and topology are grid.py's, the probes probes.py's, the state and its ledger state.py's; impact/driver.py runs
the loop.
"""
from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np

from impact.case import Case
from impact.driver import drive
from impact.eos import pressure_and_sound_speed
from impact.interrupt import BlowUp
from impact.threads import granted_threads

from .contact import apply_constraints
from .forces import bulk_viscosity, hourglass_coefficient, nodal_forces
from .grid import body_extent
from .integrate import (constrained_acceleration, energy_update, kinetic_energy, element_transit_times,
                        kinetic_energy_removed, resting_reaction, stable_time_step, viscous_work, weighted_sum)
from .liveness import Liveness
from .mesh import build_mesh
from .operators import strain_rates, volume_rate
from .output import diagnose, history_row, largest_energy_element, snapshot_fields, step_setter
from .probes import bottom_layer
from .rezone import erode, rezone_if_due
from .state import State, check_checkpoint, initial_state, resumed_state


# Below this many elements the kernels run on one thread (`threads_for`). On 2 cores, to
# 4 µs (element-steps/s, 1 thread : 2 threads): 1800 elements 2.63e6 : 2.46e6, 7200 elements
# 7.75e6 : 6.36e6, 28,800 elements 8.76e6 : 9.89e6; the records are the same bit for bit.
FEM_SERIAL_BELOW = 15000


def threads_for(n_elements: int, granted: int | None = None) -> int:
    """The run's Numba threads: one below FEM_SERIAL_BELOW elements, where a parallel region's
    start and join cost more than its work, else all the process may use (NUMBA_NUM_THREADS,
    or a study's grant: impact/threads.py). Recorded (`threads`, at the end); the results do
    not depend on it (every parallel loop writes per element or per node)."""
    return 1 if n_elements < FEM_SERIAL_BELOW else (granted_threads() if granted is None else granted)


def run(case: Case, out_dir, quiet: bool = False, resume: bool = False, checkpoint_every: int = 0,
        overwrite: bool = False) -> dict:
    """Run the FEM reference on `case`, write the record to `out_dir` (impact/driver.py);
    return the summary.

    `resume` continues the interrupted record in `out_dir` from its checkpoint;
    `checkpoint_every` > 0 publishes a resumable record every that many steps; `overwrite`
    replaces a record there (without it, a record there is an error).
    """
    before = numba.get_num_threads()
    try:
        return drive(case, out_dir, "fem", lambda: FEMRun(case), quiet=quiet,
                     resume=resume, checkpoint_every=checkpoint_every, overwrite=overwrite)
    finally:
        numba.set_num_threads(before)


class FEMRun:
    """The FEM's part of a run (impact/driver.py: SolverRun): its mesh and settings, and the
    State it steps."""

    def __init__(self, case: Case):
        self.case = case
        self.mesh = build_mesh(case)
        numba.set_num_threads(threads_for(self.mesh.n_elements))
        self.cfg = Settings.of(case)
        self.s: State | None = None

    def usable_threads(self, granted: int) -> int:
        """Of a study's grant, what this mesh can use (threads_for)."""
        return threads_for(self.mesh.n_elements, granted)

    t = property(lambda self: self.s.t)
    step_count = property(lambda self: self.s.step)
    dt_prev = property(lambda self: self.s.dt_prev)

    def check_checkpoint(self, st, where):
        check_checkpoint(len(self.case.probes) + len(bottom_layer(self.mesh)), st, where)

    def start(self):
        self.s = initial_state(self.case, self.mesh, self.cfg.rho0)

    def resume(self, st):
        self.s = resumed_state(self.case, self.mesh, st)

    def whole(self) -> bool:
        # No checkpoint before the first step has set the energy reference.
        return self.s.ledger.energy0 is not None

    def checkpoint(self, times):
        return self.s.checkpoint(times)

    history_every = property(lambda self: self.cfg.history_every)

    # The step (impact/driver.py: one_step), in the phases of the module docstring.
    def top(self):
        s, case, cfg = self.s, self.case, self.cfg
        rezone_if_due(s, case, cfg)
        live, invalid, rho, p, c = _stress(s, cfg)                                   # 1–2
        self._rho, self._p = rho, p
        if invalid.min() <= 0.0:
            # The end at an inverted element: its records hold v^{n−1/2}, the last velocity.
            self._v_rec = s.v_half
            energies_at_top(s, s.v_half)
            return "element_inverted", inversion_message(s, cfg, invalid)
        live, v_pred, rates, vol_rate = _rates(s, cfg, live, rho, p, c)
        q, force, hg_power = _forces(s, cfg, live, v_pred, rates, vol_rate, rho, p, c)  # 3
        reaction = _accelerate(s, cfg, force)
        self._v_rec = s.v_half + 0.5 * s.dt_prev * s.acc   # v^n for the records (paper eq. 8)
        if energies_at_top(s, self._v_rec):
            s.transit0 = stable_time_step(s.geometry.length, c, vol_rate, cfg.q1, cfg.q2)
        self._top = (live, rho, p, c, q, rates, vol_rate, reaction, hg_power)
        return None

    def history_row(self, fresh):
        s = self.s
        return history_row(s.t, s.x, self._v_rec, s.M, self.cfg.radius, self.cfg.rho0, self._p, self._rho,
                           s.probes_now(), s.ledger, body_extent(s.x, s.alive, s.nr, s.nz, s.conn, s.m_el, s.body_table))

    def snapshot(self):
        s = self.s
        return snapshot_fields(s.x, self._v_rec, self._p, self._rho, s.conn, len(s.x), s.alive)

    def check(self):
        s = self.s
        live, rho, p = self._top[0], self._rho, self._p
        if live.unsound(s.x, self._v_rec, s.E, rho, p):
            raise BlowUp(diagnose(s.t, s.x, self._v_rec, s.E, np.where(s.alive, rho, 1.0), p, s.conn))
        return eroded_too_much(s, self.case)

    def energy_balance(self):
        s = self.s
        return (s.ledger.total(), s.ledger.energy0, self.cfg.max_energy_error, "fem.max_energy_error", s.t,
                lambda: largest_energy_element(s.E, self._rho, self._p, s.x, s.conn))

    def stable_step(self):
        live, rho, p, c, q, rates, vol_rate, reaction, hg_power = self._top
        return stable_step(self.s, self.cfg, c, vol_rate)

    def advance(self, dt, t_next):
        live, rho, p, c, q, rates, vol_rate, reaction, hg_power = self._top
        _advance(self.s, self.cfg, dt, t_next, live, rho, p, c, q, rates, vol_rate, reaction, hg_power)  # 4–5

    def energy(self):
        s = self.s
        return s.ledger.total(), s.ledger.energy0

    def probes_summary(self) -> dict:
        return {pp.name: {"element": pp.element, "r0": pp.r0, "z0": pp.z0} for pp in self.s.probes if not pp.layer}

    def layer_summary(self) -> dict:
        layer = [pp for pp in self.s.probes if pp.layer]
        return {"names": [pp.name for pp in layer], "r0": [pp.r0 for pp in layer],
                "z0": layer[0].z0 if layer else 0.0,
                "measured_by": "tracers at the centres of the initial mesh's lowest element row, ordered by radius "
                               "(reference_fem/probes.py bottom_layer; the ALE rezone carries them)"}

    def summary(self, loop_s: float, wall_s: float, step0: int) -> dict:
        s, case = self.s, self.case
        n_el = s.n_elements
        return {
            "n_elements": n_el, "n_nodes": len(s.x), "element_size": list(self.mesh.element_size),
            # Throughput of the time loop (set-up and compilation excluded, impact/driver.py).
            "loop_s": loop_s,
            "element_steps_per_s": n_el * (s.step - step0) / loop_s if loop_s > 0 else 0.0,
            "hourglass_energy": s.ledger.hourglass_energy, "contact_energy": s.ledger.contact_energy,
            "threads": numba.get_num_threads(),
            "mode": case["fem.mode"], "validity": case["fem.validity"], "rezones": s.rezones,
            "remeshes": s.remeshes, "grid_final": [s.nr, s.nz],
            "remap_energy": s.ledger.remap_energy,
            "eroded_elements": int((~s.alive).sum()), "eroded_energy": s.ledger.eroded_energy,
            "eroded_mass_fraction": s.ledger.eroded_mass / float(s.M.sum()),
            "mass_total": float(s.M.sum()),
        }


@dataclasses.dataclass
class Settings:
    """What the loop reads from the case, resolved once: the model and the numerical choices."""
    ale: bool
    by_corners: bool          # fem.validity = "corners": inversion by corner Jacobians
    eos: object
    rho0: float
    q1: float
    q2: float
    qh: float
    viscosity: float
    history_every: int
    radial_fixed: bool        # fem.uniaxial_strain
    wall_pulls: bool          # impact.wall = "bilateral"
    erosion_ratio: float      # ALE erosion (fem.ale_erosion_dt_ratio); 0 in the Lagrangian mode
    max_energy_error: float
    courant: float
    radius: float             # the body's initial radius: impact/integrals.py's cylinder

    @classmethod
    def of(cls, case: Case) -> "Settings":
        ale = case["fem.mode"] == "ale"
        return cls(ale=ale, by_corners=case["fem.validity"] == "corners", eos=case.eos(), rho0=case.rho0,
                   q1=case["fem.bulk_q1"], q2=case["fem.bulk_q2"], qh=case["fem.hourglass_qh"],
                   viscosity=case["material.viscosity"], history_every=case["fem.history_every"],
                   radial_fixed=case["fem.uniaxial_strain"], wall_pulls=case["impact.wall"] == "bilateral",
                   erosion_ratio=case["fem.ale_erosion_dt_ratio"] if ale else 0.0,
                   max_energy_error=case["fem.max_energy_error"], courant=case["fem.courant"],
                   radius=case.radius)


def _stress(s: State, cfg: Settings):
    """Steps 1–2 at x^n: the elements' validity (≤ 0 is inverted), ρ = m_e/V, and p, c from
    the shared EOS (design §5); no stress where an element is eroded."""
    volume, dvdx, b, area, r_c, length, min_jac = s.geometry
    n_el = s.n_elements
    p, c = np.empty(n_el), np.empty(n_el)
    live = Liveness(s.alive)
    invalid = live.validity(min_jac if cfg.by_corners else volume)
    rho = live.density(s.m_el, np.abs(volume), cfg.rho0)
    # E is per initial volume; the shared EOS takes e = E/ρ0 per mass.
    pressure_and_sound_speed(rho, s.E / cfg.rho0, cfg.eos, p, c)
    live.zero(p, c, rho, b, dvdx)   # no material, no stress; a flattened element's gradients are not finite
    return live, invalid, rho, p, c


def inversion_message(s: State, cfg: Settings, invalid) -> str:
    """The words of the run's end at an inverted element: which, how and where."""
    x, conn, t = s.x, s.conn, s.t
    volume, min_jac = s.geometry.volume, s.geometry.min_jac
    e_bad = int(np.argmin(invalid))
    what = (f"corner Jacobian {min_jac[e_bad]:.3g} cm^2" if cfg.by_corners
            else f"one-point volume {volume[e_bad]:.3g} cm^3")
    return (f"element {e_bad} inverted at t = {t:.6g} us (step {s.step}): {what}, "
            f"nodes {conn[e_bad].tolist()} at {x[conn[e_bad]].round(5).tolist()}")


def energies_at_top(s: State, v):
    """The ledger's kinetic and internal energies at t^n (v: v^n, or v^{n−1/2} at an
    inversion); the first step's are the initial total."""
    ledger = s.ledger
    ledger.kinetic, ledger.internal = kinetic_energy(s.M, v), weighted_sum(s.E, s.V0)
    if ledger.energy0 is None:
        ledger.energy0 = ledger.total()
        return True
    return False


def _rates(s: State, cfg: Settings, live: Liveness, rho, p, c):
    """Strain and volume rates from v^n predicted with the last acceleration; ALE erosion of
    the elements whose transit time collapsed (design §5), which changes who is alive."""
    volume, dvdx, b, area, r_c, length, min_jac = s.geometry
    v_pred = s.v_half + 0.5 * s.dt_prev * s.acc
    rates = strain_rates(v_pred, s.conn, b, r_c)
    vol_rate = volume_rate(v_pred, s.conn, dvdx) / live.divisor(volume)
    if cfg.erosion_ratio > 0.0 and s.ledger.energy0 is not None:
        thin = s.alive & (element_transit_times(length, c, vol_rate, cfg.q1, cfg.q2) < cfg.erosion_ratio * s.transit0)
        if thin.any():
            ledger = s.ledger
            ledger.eroded_energy, ledger.eroded_mass = erode(thin, s.alive, s.E, s.E_before, s.V0, s.m_el,
                                                             ledger.eroded_energy, ledger.eroded_mass)
            live = Liveness(s.alive)
            live.zero(rho)
    live.zero(p, c, vol_rate, rates)
    return live, v_pred, rates, vol_rate


def _forces(s: State, cfg: Settings, live: Liveness, v_pred, rates, vol_rate, rho, p, c):
    """Step 3's nodal forces: pressure, bulk viscosity q, physical viscosity and hourglass
    (design §5). Returns (q, force, hourglass power)."""
    volume, dvdx, b, area, r_c, length, min_jac = s.geometry
    q = bulk_viscosity(rho, length, c, vol_rate, cfg.q1, cfg.q2)
    hg_coef = hourglass_coefficient(cfg.qh, rho, c, r_c, area)
    live.zero(hg_coef)
    force, hg_power = nodal_forces(s.x, v_pred, s.conn, dvdx, p + q, b, volume, r_c, rates, cfg.viscosity, hg_coef,
                                   s.node_start, s.node_elements, s.node_corners)
    return q, force, hg_power


def _accelerate(s: State, cfg: Settings, force):
    """a = f/M under the constraints, which act on the acceleration too, so v^n (records,
    kinetic energy) and the free velocity respect them: v_r = 0 on the axis (or everywhere in
    the uniaxial mode), and a node resting on the wall is not pulled into it. Returns the
    resting nodes' reaction (part of wall.force)."""
    s.acc, held = constrained_acceleration(force, s.M, s.x, s.on_axis, cfg.radial_fixed, cfg.wall_pulls)
    return resting_reaction(force, s.M, held)


def eroded_too_much(s: State, case: Case) -> str | None:
    """The words of an ALE run's end at too much eroded mass (fem.ale_max_eroded_mass), or None."""
    M = s.M
    if s.ledger.eroded_mass > case["fem.ale_max_eroded_mass"] * M.sum():
        return (f"eroded mass {s.ledger.eroded_mass / M.sum():.3%} of the total at t = {s.t:.6g} us (step {s.step}) "
                f"exceeds fem.ale_max_eroded_mass = {case['fem.ale_max_eroded_mass']}")
    return None


def stable_step(s: State, cfg: Settings, c, vol_rate):
    """Step 3's stable Δt (design §5), the first step's (for the collapse check) and who sets
    it; the rezone's references are the first step's Δt."""
    length = s.geometry.length
    dt = cfg.courant * stable_time_step(length, c, vol_rate, cfg.q1, cfg.q2)
    if s.dt_reference == math.inf:
        s.dt_reference = dt
    if s.dt_remesh_reference == math.inf:
        s.dt_remesh_reference = dt
    return dt, cfg.courant * s.transit0, lambda: step_setter(length, c, vol_rate, cfg, s.x, s.conn)


def _advance(s: State, cfg: Settings, dt, t_next, live: Liveness, rho, p, c, q, rates, vol_rate, reaction, hg_power):
    """Steps 4–5 over the driver's Δt: v^{n+1/2} by the central difference under the axis and
    wall constraints, x^{n+1}, the new geometry and the energy in closed form (design §5)."""
    x, t = s.x, s.t
    volume, length = s.geometry.volume, s.geometry.length
    dt_mean = 0.5 * (s.dt_prev + dt)
    s.v_half += dt_mean * s.acc
    v_free = s.v_half.copy()
    wall_dv = apply_constraints(x, s.v_half, dt, s.on_axis, cfg.radial_fixed, cfg.wall_pulls)
    s.ledger.wall_force = reaction + weighted_sum(s.M, wall_dv) / dt_mean
    # LS-DYNA reports this as sliding-interface energy: ½M(|v_free|² − |v|²) of the
    # constrained nodes, so the balance K + I + hourglass + contact is closed.
    s.ledger.contact_energy += kinetic_energy_removed(s.M, v_free, s.v_half)
    s.ledger.hourglass_energy += dt * float(hg_power.sum())
    work = viscous_work(rates, volume, cfg.viscosity, dt)
    x += dt * s.v_half
    volume_old = volume
    s.update_geometry()
    volume = s.geometry.volume
    E = s.E
    s.E_before = E
    s.E = energy_update(E, s.V0, volume_old, volume, p, q, live.density(s.m_el, volume, cfg.rho0), work, cfg.eos)
    live.zero(s.E)
    s.t = t_next
    s.step += 1
    s.dt_prev = dt
