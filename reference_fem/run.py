"""The FEM run: case → r–z mesh → explicit central-difference loop → run record (design §5).

One step, from t^n (x^n, v^{n−1/2}, E^n per element):
  1. geometry at x^n (volume, ∂V/∂x, b, corner Jacobians: stop if one is ≤ 0);
  2. ρ = m_e/V, p from the shared EOS, rates and bulk viscosity q from v^n (predicted);
  3. nodal forces, a = f/M; history/snapshot at t^n; Δt = 0.9·min l/(Q + √(Q² + c²));
  4. v^{n+1/2} by the central difference, axis and wall constraints, x^{n+1};
  5. energy per element in closed form, dU = −(½(p^n + p^{n+1}) + q) dV + viscous work.
ALE mode rezones and remaps at the top of a step when the mesh degrades, and may erode an
element the rezone cannot save (rezone.py, over the remap of ale.py and remesh.py). The grid's
order and topology are grid.py's, the probes probes.py's; impact/driver.py runs the loop.
"""
from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np

from impact.case import Case
from impact.driver import drive
from impact.eos import pressure_and_sound_speed
from impact.interrupt import BlowUp, check_energy_drift, check_time_step
from impact.reading import check_state, StateField
from impact.schedule import TIME_EPS, OutputTimes

from .contact import apply_constraints
from .forces import bulk_viscosity, hourglass_coefficient, nodal_forces, node_element_lists
from .integrate import (constrained_acceleration, count_unsound, energy_update, kinetic_energy,
                        element_transit_times, kinetic_energy_removed, resting_reaction, stable_time_step,
                        viscous_work, weighted_sum)
from .grid import BodyTable, body_extent, grid_order, grid_topology
from .mesh import build_mesh
from .operators import element_geometry, strain_rates, volume_rate
from .probes import ProbePoint, ProbeTable, probe_values
from .rezone import erode, rezone_if_due



# The state a checkpoint holds; the geometry is a function of x and is recomputed on resume.
# (ALE changes element and nodal masses and moves the probes, so they are state too.)
STATE_ARRAYS = ("x", "v_half", "acc", "E", "m_el", "V0", "M", "probe_elements", "probe_weights", "pending_snapshots",
                "alive", "E_before")
STATE_NUMBERS = ("t", "step", "dt_prev", "dt_reference", "hourglass_energy", "contact_energy", "remap_energy", "rezones",
                 "wall_force", "energy0", "kinetic", "internal", "nr", "nz", "remeshes", "dt_remesh_reference",
                 "eroded_energy", "eroded_mass", "transit0")
# The numbers of the checkpoint that are the energy ledger's (State.ledger).
LEDGER_NUMBERS = ("hourglass_energy", "contact_energy", "remap_energy", "eroded_energy", "eroded_mass", "wall_force",
                  "energy0", "kinetic", "internal")
# The largest grid a checkpoint may name (elements a side): beyond any machine's memory.
MAX_GRID_SIDE = 1 << 16


def check_checkpoint(n_probes: int, st: dict, where):
    """RecordError unless `st` is a checkpoint of a run with `n_probes` probes
    (impact.records.check_state): its grid (nr × nz elements, (nr+1)(nz+1) nodes, a remesh
    may have changed it) sizes every array, and the probes' elements lie in it."""
    check_state(st, {"nr": StateField("i", (), 1, MAX_GRID_SIDE), "nz": StateField("i", (), 1, MAX_GRID_SIDE)},
                where)
    nr, nz = int(st["nr"]), int(st["nz"])
    n_el, n_nodes = nr * nz, (nr + 1) * (nz + 1)
    nodal, element = StateField("f", (n_nodes, 2)), StateField("f", (n_el,))
    fields = {"x": nodal, "v_half": nodal, "acc": nodal, "E": element, "E_before": element, "m_el": element,
              "V0": element, "M": StateField("f", (n_nodes,)), "alive": StateField("b", (n_el,)),
              "probe_elements": StateField("i", (n_probes,), 0, n_el), "probe_weights": StateField("f", (n_probes, 4)),
              "pending_snapshots": StateField("f", (None,)), "step": StateField("i", (), 1, None),
              "rezones": StateField("i", (), 0, None), "remeshes": StateField("i", (), 0, None)}
    # The references are +inf until their first step; every other number is finite.
    fields.update({k: StateField("f") for k in STATE_NUMBERS
                   if k not in fields and k not in ("nr", "nz", "dt_reference", "dt_remesh_reference", "transit0")})
    check_state(st, fields, where)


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

    t = property(lambda self: self.s.t)
    step_count = property(lambda self: self.s.step)
    dt_prev = property(lambda self: self.s.dt_prev)

    def check_checkpoint(self, st, where):
        check_checkpoint(len(self.case.probes), st, where)

    def start(self):
        self.s = _initial_state(self.case, self.mesh, self.cfg.rho0)

    def resume(self, st):
        self.s = _resumed_state(self.case, self.mesh, st)

    def whole(self) -> bool:
        # No checkpoint before the first step has set the energy reference.
        return self.s.ledger.energy0 is not None

    def checkpoint(self, times):
        return self.s.checkpoint(times)

    def step(self, times, writer, loop, shaped_by_end) -> bool:
        return step(self.s, self.case, self.cfg, times, writer, loop, shaped_by_end)

    def energy(self):
        s = self.s
        return s.ledger.total(), s.ledger.energy0

    def probes_summary(self) -> dict:
        return {pp.name: {"element": pp.element, "r0": pp.r0, "z0": pp.z0} for pp in self.s.probes}

    def summary(self, loop_s: float, wall_s: float, step0: int) -> dict:
        s, case = self.s, self.case
        n_el = s.n_elements
        return {
            "n_elements": n_el, "n_nodes": len(s.x), "element_size": list(self.mesh.element_size),
            "element_steps_per_s": n_el * (s.step - step0) / wall_s if wall_s > 0 else 0.0,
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
    min_dt_ratio: float
    max_steps: int

    @classmethod
    def of(cls, case: Case) -> "Settings":
        ale = case["fem.mode"] == "ale"
        return cls(ale=ale, by_corners=case["fem.validity"] == "corners", eos=case.eos(), rho0=case.rho0,
                   q1=case["fem.bulk_q1"], q2=case["fem.bulk_q2"], qh=case["fem.hourglass_qh"],
                   viscosity=case["material.viscosity"], history_every=case["fem.history_every"],
                   radial_fixed=case["fem.uniaxial_strain"], wall_pulls=case["impact.wall"] == "bilateral",
                   erosion_ratio=case["fem.ale_erosion_dt_ratio"] if ale else 0.0,
                   max_energy_error=case["fem.max_energy_error"], courant=case["fem.courant"],
                   min_dt_ratio=case["fem.min_dt_ratio"], max_steps=case["fem.max_steps"])


@dataclasses.dataclass
class Ledger:
    """The energy bookkeeping of a run (design §5): what closes the balance K + I + hourglass +
    contact + remap + eroded, the wall's force, and the initial total it is judged against."""
    hourglass_energy: float = 0.0
    contact_energy: float = 0.0   # kinetic energy the kinematic wall removes (inelastic node stops)
    remap_energy: float = 0.0     # what the ALE remap could not balance (reference_fem/ale.py)
    eroded_energy: float = 0.0    # internal energy of the eroded elements when they left
    eroded_mass: float = 0.0
    wall_force: float = 0.0
    energy0: float | None = None
    kinetic: float = math.nan
    internal: float = math.nan

    def total(self) -> float:
        return (self.kinetic + self.internal + self.hourglass_energy + self.contact_energy + self.remap_energy
                + self.eroded_energy)


@dataclasses.dataclass
class State:
    """Everything the loop carries from one step to the next, at the top of a step (t^n):
    the nodes and elements, the grid (a remesh replaces it), the geometry at x (derived, not
    checkpointed), the probes and the clock; the energy bookkeeping is its `ledger`. A
    checkpoint is the fields of STATE_ARRAYS + STATE_NUMBERS (the ledger's among them)."""
    x: np.ndarray
    v_half: np.ndarray          # v^{n−1/2}
    acc: np.ndarray
    E: np.ndarray               # internal energy per initial volume
    E_before: np.ndarray        # E before the last energy update (erosion of a folded element)
    m_el: np.ndarray
    V0: np.ndarray
    M: np.ndarray               # lumped nodal masses
    alive: np.ndarray           # not eroded
    nr: int
    nz: int
    conn: np.ndarray
    order: np.ndarray
    on_axis: np.ndarray
    node_start: np.ndarray
    node_elements: np.ndarray
    node_corners: np.ndarray
    probes: list
    t: float = 0.0
    step: int = 0
    dt_prev: float = 0.0
    dt_reference: float = math.inf         # ALE: the stable Δt after the last rezone (or the first step)
    dt_remesh_reference: float = math.inf  # ALE: the stable Δt after the last remesh (or the first step)
    rezones: int = 0
    remeshes: int = 0
    transit0: float = math.inf
    geometry: tuple = ()          # element_geometry(x, conn): volume, dvdx, b, area, r_c, length, min_jac
    probe_table: "ProbeTable | None" = None   # of `probes` (derived; None after they move)
    body_table: "BodyTable" = dataclasses.field(default_factory=lambda: BodyTable())
    ledger: Ledger = dataclasses.field(default_factory=Ledger)

    @property
    def n_elements(self) -> int:
        return self.nr * self.nz

    def update_geometry(self):
        self.geometry = element_geometry(self.x, self.conn)

    def probes_now(self) -> "ProbeTable":
        if self.probe_table is None:
            self.probe_table = ProbeTable(self.probes)
        return self.probe_table

    def checkpoint(self, times: OutputTimes) -> dict:
        """The state keyed as STATE_ARRAYS + STATE_NUMBERS."""
        out = {k: getattr(self.ledger if k in LEDGER_NUMBERS else self, k) for k in STATE_ARRAYS + STATE_NUMBERS
               if k not in ("probe_elements", "probe_weights", "pending_snapshots")}
        out["probe_elements"] = np.array([pp.element for pp in self.probes], dtype=np.int64)
        out["probe_weights"] = np.array([pp.weights for pp in self.probes]).reshape(len(self.probes), 4)
        out["pending_snapshots"] = np.array(times.pending, dtype=float)
        return out

    def set_grid(self, x, nr, nz, case):
        """A new grid of nr × nz elements over the nodes x (after a remesh, or on resume)."""
        self.nr, self.nz = nr, nz
        (self.conn, self.order, self.on_axis, self.node_start, self.node_elements,
         self.node_corners) = grid_topology(x, nr, nz, case.radius)


def _mesh_fields(case, mesh) -> dict:
    """The State fields of the case's own grid: connectivity, axis nodes, node → element
    lists and the probes."""
    nr, nz = mesh.shape
    conn = mesh.elements
    return dict(nr=nr, nz=nz, conn=conn, order=grid_order(nr, nz), on_axis=mesh.nodes[:, 0] <= 1e-12 * case.radius,
                **dict(zip(("node_start", "node_elements", "node_corners"), node_element_lists(conn, mesh.n_nodes))),
                probes=[ProbePoint(pr.name, pr.r, pr.z, mesh) for pr in case.probes])


def _initial_state(case, mesh, rho0) -> State:
    """The state at t = 0: the mesh's nodes moving at the impact velocity, at rest inside."""
    return _state_from_nodes(case, mesh, mesh.nodes.copy(), rho0)


def _state_from_nodes(case, mesh, x, rho0) -> State:
    """The state at t = 0 over the nodes x of the mesh's grid (element masses from their
    volumes at x, the nodal masses the mesh's own)."""
    n_nodes, n_el = mesh.n_nodes, mesh.n_elements
    geometry = element_geometry(x, mesh.elements)
    V0 = geometry[0].copy()
    v_half = np.zeros((n_nodes, 2))
    v_half[:, 1] = -case.velocity
    E = np.full(n_el, case["material.eos.E0"])
    return State(x=x, v_half=v_half, acc=np.zeros((n_nodes, 2)), E=E, E_before=E, m_el=rho0 * V0, V0=V0,
                 M=mesh.lumped_mass.copy(), alive=np.ones(n_el, dtype=np.bool_), geometry=geometry,
                 **_mesh_fields(case, mesh))


def _resumed_state(case, mesh, st) -> State:
    """The state of a checkpoint (arrays copied: the loop changes some in place)."""
    arrays = {k: st[k].copy() for k in ("x", "v_half", "acc", "E", "m_el", "V0", "M", "alive", "E_before")}
    numbers = {k: float(st[k]) for k in ("t", "dt_prev", "dt_reference", "transit0", "dt_remesh_reference")}
    ledger = Ledger(**{k: float(st[k]) for k in LEDGER_NUMBERS})
    counts = {k: int(st[k]) for k in ("step", "rezones", "remeshes")}
    s = State(**arrays, **numbers, **counts, **_mesh_fields(case, mesh), ledger=ledger)
    if s.remeshes:
        s.set_grid(s.x, int(st["nr"]), int(st["nz"]), case)
    for pp, k, w in zip(s.probes, st["probe_elements"], st["probe_weights"]):
        pp.move_to(int(k), w, s.conn)
    s.probe_table = None
    s.update_geometry()
    return s


def step(s: State, case: Case, cfg: Settings, times: OutputTimes, writer, loop, shaped_by_end=None) -> bool:
    """One step of the module docstring from t^n to t^{n+1}; the records of t^n are written
    on the way. Returns True, without advancing, when the run ends at t^n: its last time, or
    an inverted element or too much eroded mass (loop.status and loop.message say which).
    `shaped_by_end()` is called when the end time shortens this step's Δt, before the step
    changes any array of its top state in place."""
    rezone_if_due(s, case, cfg)
    rho0, t = cfg.rho0, s.t
    x, conn, alive, E, V0, m_el, M = s.x, s.conn, s.alive, s.E, s.V0, s.m_el, s.M
    volume, dvdx, b, area, r_c, length, min_jac = s.geometry
    n_el = s.n_elements
    p, c = np.empty(n_el), np.empty(n_el)
    live = Liveness(alive)
    invalid = live.validity(min_jac if cfg.by_corners else volume)
    rho = live.density(m_el, np.abs(volume), rho0)
    # E is per initial volume; the shared EOS takes e = E/ρ0 per mass.
    pressure_and_sound_speed(rho, E / rho0, cfg.eos, p, c)
    live.zero(p, c, rho, b, dvdx)   # no material, no stress; a flattened element's gradients are not finite
    if invalid.min() <= 0.0:
        e_bad = int(np.argmin(invalid))
        loop.status = "element_inverted"
        what = (f"corner Jacobian {min_jac[e_bad]:.3g} cm^2" if cfg.by_corners
                else f"one-point volume {volume[e_bad]:.3g} cm^3")
        loop.message = (f"element {e_bad} inverted at t = {t:.6g} us (step {s.step}): {what}, "
                        f"nodes {conn[e_bad].tolist()} at {x[conn[e_bad]].round(5).tolist()}")
        # The state at the inversion stays in the records (velocity v^{n−1/2}).
        ledger = s.ledger
        ledger.kinetic, ledger.internal = kinetic_energy(M, s.v_half), weighted_sum(E, V0)
        ledger.energy0 = ledger.kinetic + ledger.internal if ledger.energy0 is None else ledger.energy0
        writer.add_history(_history_row(t, x, s.v_half, p, rho, s.probes_now(), ledger,
                                        body_extent(x, alive, s.nr, s.nz, conn, m_el, s.body_table)))
        # The run's end: its final state is a snapshot, as at a complete run's t_end.
        if not writer.snapshots or writer.snapshots[-1][0] < t - TIME_EPS:
            _snapshot(writer, t, x, s.v_half, p, rho, conn, len(x), alive)
        return True
    # Rates, q and hourglass forces from v^n predicted with the last acceleration.
    v_pred = s.v_half + 0.5 * s.dt_prev * s.acc
    rates = strain_rates(v_pred, conn, b, r_c)
    vol_rate = volume_rate(v_pred, conn, dvdx) / live.divisor(volume)
    if cfg.erosion_ratio > 0.0 and s.ledger.energy0 is not None:
        thin = alive & (element_transit_times(length, c, vol_rate, cfg.q1, cfg.q2) < cfg.erosion_ratio * s.transit0)
        if thin.any():
            ledger = s.ledger
            ledger.eroded_energy, ledger.eroded_mass = erode(thin, alive, E, s.E_before, V0, m_el, ledger.eroded_energy,
                                                             ledger.eroded_mass)
            live = Liveness(alive)
            live.zero(rho)
    live.zero(p, c, vol_rate, rates)
    q = bulk_viscosity(rho, length, c, vol_rate, cfg.q1, cfg.q2)
    hg_coef = hourglass_coefficient(cfg.qh, rho, c, r_c, area)
    live.zero(hg_coef)
    force, hg_power = nodal_forces(x, v_pred, conn, dvdx, p + q, b, volume, r_c, rates, cfg.viscosity, hg_coef,
                                   s.node_start, s.node_elements, s.node_corners)
    # Constraints act on the acceleration too, so v^n (records, kinetic energy) and the free
    # velocity below respect them: v_r = 0 on the axis (or everywhere in the uniaxial mode),
    # and a node resting on the wall is not pulled into it.
    s.acc, held = constrained_acceleration(force, M, x, s.on_axis, cfg.radial_fixed, cfg.wall_pulls)
    reaction = resting_reaction(force, M, held)
    v_now = s.v_half + 0.5 * s.dt_prev * s.acc   # v^n for the records (paper eq. 8)

    s.ledger.kinetic, s.ledger.internal = kinetic_energy(M, v_now), weighted_sum(E, V0)
    if s.ledger.energy0 is None:
        s.ledger.energy0 = s.ledger.total()
        s.transit0 = stable_time_step(length, c, vol_rate, cfg.q1, cfg.q2)
    snap_now = times.snapshot_due(t)
    last = times.finished(t)
    if s.step % cfg.history_every == 0 or snap_now or last:
        writer.add_history(_history_row(t, x, v_now, p, rho, s.probes_now(), s.ledger,
                                        body_extent(x, alive, s.nr, s.nz, conn, m_el, s.body_table)))
    if snap_now:
        _snapshot(writer, t, x, v_now, p, rho, conn, len(x), alive)
        times.snapshot_taken()
    if live.unsound(x, v_now, E, rho, p):
        raise BlowUp(_diagnose(t, x, v_now, E, np.where(alive, rho, 1.0), p, conn))
    if s.ledger.eroded_mass > case["fem.ale_max_eroded_mass"] * M.sum():
        loop.status = "failed"
        loop.message = (f"eroded mass {s.ledger.eroded_mass / M.sum():.3%} of the total at t = {t:.6g} us "
                        f"(step {s.step}) "
                        f"exceeds fem.ale_max_eroded_mass = {case['fem.ale_max_eroded_mass']}")
        return True
    check_energy_drift(s.ledger.total(), s.ledger.energy0, cfg.max_energy_error, "fem.max_energy_error", t,
                       lambda: _largest_energy_element(E, rho, p, x, conn))
    if last:
        return True

    dt = cfg.courant * stable_time_step(length, c, vol_rate, cfg.q1, cfg.q2)
    check_time_step(dt, cfg.courant * s.transit0, t, times.t_end, s.step, cfg.min_dt_ratio,
                    cfg.max_steps, "fem", lambda: _step_setter(length, c, vol_rate, cfg, x, conn))
    if s.dt_reference == math.inf:
        s.dt_reference = dt
    if s.dt_remesh_reference == math.inf:
        s.dt_remesh_reference = dt
    dt, t_next = times.step(t, dt)
    if times.shaped_by_end and shaped_by_end is not None:
        shaped_by_end()
    dt_mean = 0.5 * (s.dt_prev + dt)
    s.v_half += dt_mean * s.acc
    v_free = s.v_half.copy()
    wall_dv = apply_constraints(x, s.v_half, dt, s.on_axis, cfg.radial_fixed, cfg.wall_pulls)
    s.ledger.wall_force = reaction + weighted_sum(M, wall_dv) / dt_mean
    # LS-DYNA reports this as sliding-interface energy: ½M(|v_free|² − |v|²) of the
    # constrained nodes, so the balance K + I + hourglass + contact is closed.
    s.ledger.contact_energy += kinetic_energy_removed(M, v_free, s.v_half)
    s.ledger.hourglass_energy += dt * float(hg_power.sum())
    work = viscous_work(rates, volume, cfg.viscosity, dt)
    x += dt * s.v_half
    volume_old = volume
    s.update_geometry()
    volume = s.geometry[0]
    s.E_before = E
    s.E = energy_update(E, V0, volume_old, volume, p, q, live.density(m_el, volume, rho0), work, cfg.eos)
    live.zero(s.E)
    s.t = t_next
    s.step += 1
    s.dt_prev = dt
    return False


class Liveness:
    """Which elements still carry the body (ALE erosion, design §5) and what a step does with
    the others: an eroded element has no stress, no density in the records, no hourglass
    force and no volume rate, and is never judged for inversion or unsoundness. With every
    element alive each method is the plain expression, so a run without erosion computes
    exactly what it would without this object."""

    def __init__(self, alive):
        self.alive = alive
        self.dead = None if alive.all() else ~alive

    def validity(self, invalid):
        """The inversion measure, +inf where an element is eroded (it may be folded)."""
        return invalid if self.dead is None else np.where(self.dead, math.inf, invalid)

    def density(self, m_el, volume, rho0):
        """m_e / V, and ρ0 where an element is eroded (its volume may be ≤ 0: the EOS sees it at rest)."""
        if self.dead is None:
            return m_el / volume
        return np.where(self.dead, rho0, m_el / np.where(self.dead, 1.0, volume))

    def divisor(self, volume):
        """The volume to divide a rate by: 1 where an element is eroded."""
        return volume if self.dead is None else np.where(self.dead, 1.0, volume)

    def zero(self, *arrays):
        """Set the eroded elements' entries of each per-element array to 0, in place."""
        if self.dead is not None:
            for a in arrays:
                a[self.dead] = 0.0

    def unsound(self, x, v, E, rho, p) -> int:
        """Non-finite or non-positive values among the nodes and the live elements."""
        if self.dead is None:
            return count_unsound(x, v, E, rho, p)
        return count_unsound(x, v, E[self.alive], rho[self.alive], p[self.alive])


def _step_setter(length, c, vol_rate, cfg, x, conn):
    """The element whose transit time sets the step, as words (the collapse check's culprit)."""
    transit = element_transit_times(length, c, vol_rate, cfg.q1, cfg.q2)
    e = int(np.nanargmin(np.where(np.isnan(transit), -np.inf, transit)))
    return (f"the step is set by element {e}: length {length[e]:.4g} cm, c = {c[e]:.4g} cm/us, volume rate "
            f"{vol_rate[e]:.4g} /us, nodes {conn[e].tolist()} at {x[conn[e]].round(5).tolist()}")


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


def _history_row(t, x, v, p, rho, table: ProbeTable, ledger: Ledger, body):
    values = probe_values(x, v, p, rho, table.element, table.nodes, table.weights, table.r0)
    row = {"t": t}
    row.update(zip(table.columns, values.ravel().tolist()))
    row["energy.kinetic"] = ledger.kinetic
    row["energy.internal"] = ledger.internal
    row["energy.hourglass"] = ledger.hourglass_energy
    row["energy.contact"] = ledger.contact_energy
    row["energy.remap"] = ledger.remap_energy
    row["energy.eroded"] = ledger.eroded_energy
    row["energy.total"] = ledger.total()
    row["wall.force"] = ledger.wall_force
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
