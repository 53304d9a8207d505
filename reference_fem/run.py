"""The FEM run: case → r–z mesh → explicit central-difference loop → run record (design §5).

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

import dataclasses
import math

import numba
import numpy as np
from numba import njit
from scipy import ndimage

from impact.case import Case
from impact.contract import PROBE_QUANTITIES
from impact.driver import drive
from impact.eos import pressure_and_sound_speed
from impact.interrupt import BlowUp, check_energy_drift, check_time_step
from impact.records import StateField, check_state
from impact.schedule import TIME_EPS, OutputTimes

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
        """A tracer (design §5 ALE): the material point where the mesh carried it, found again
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
        initial_nodes=None, dt_scale: float = 1.0, overwrite: bool = False) -> dict:
    """Run the FEM reference on `case`, write the record to `out_dir` (impact/driver.py);
    return the summary.

    `resume` continues the interrupted record in `out_dir` from its checkpoint;
    `checkpoint_every` > 0 publishes a resumable record every that many steps; `overwrite`
    replaces a record there (without it, a record there is an error).
    `initial_nodes` replaces the mesh's initial node positions and `dt_scale` multiplies the
    stable time step: both exist to force failures in tests, not for production runs.
    """
    before = numba.get_num_threads()
    try:
        return drive(case, out_dir, "fem", lambda: FEMRun(case, initial_nodes, dt_scale), quiet=quiet,
                     resume=resume, checkpoint_every=checkpoint_every, overwrite=overwrite)
    finally:
        numba.set_num_threads(before)


class FEMRun:
    """The FEM's part of a run (impact/driver.py: SolverRun): its mesh and settings, and the
    State it steps."""

    def __init__(self, case: Case, initial_nodes=None, dt_scale: float = 1.0):
        self.case = case
        self.mesh = build_mesh(case)
        numba.set_num_threads(threads_for(self.mesh.n_elements))
        self.cfg = Settings.of(case, dt_scale)
        self.initial_nodes = initial_nodes
        self.s: State | None = None

    t = property(lambda self: self.s.t)
    step_count = property(lambda self: self.s.step)
    dt_prev = property(lambda self: self.s.dt_prev)

    def check_checkpoint(self, st, where):
        check_checkpoint(len(self.case.probes), st, where)

    def start(self):
        self.s = _initial_state(self.case, self.mesh, self.initial_nodes, self.cfg.rho0)

    def resume(self, st):
        self.s = _resumed_state(self.case, self.mesh, st)

    def whole(self) -> bool:
        # No checkpoint before the first step has set the energy reference.
        return self.s.energy0 is not None

    def checkpoint(self, times):
        return self.s.checkpoint(times)

    def step(self, times, writer, loop, shaped_by_end) -> bool:
        return step(self.s, self.case, self.cfg, times, writer, loop, shaped_by_end)

    def energy(self):
        s = self.s
        return (s.kinetic + s.internal + s.hourglass_energy + s.contact_energy + s.remap_energy + s.eroded_energy,
                s.energy0)

    def probes_summary(self) -> dict:
        return {pp.name: {"element": pp.element, "r0": pp.r0, "z0": pp.z0} for pp in self.s.probes}

    def summary(self, loop_s: float, wall_s: float, step0: int) -> dict:
        s, case = self.s, self.case
        n_el = s.n_elements
        return {
            "n_elements": n_el, "n_nodes": len(s.x), "element_size": list(self.mesh.element_size),
            "element_steps_per_s": n_el * (s.step - step0) / wall_s if wall_s > 0 else 0.0,
            "hourglass_energy": s.hourglass_energy, "contact_energy": s.contact_energy,
            "threads": numba.get_num_threads(),
            "mode": case["fem.mode"], "validity": case["fem.validity"], "rezones": s.rezones,
            "remeshes": s.remeshes, "grid_final": [s.nr, s.nz],
            "remap_energy": s.remap_energy,
            "eroded_elements": int((~s.alive).sum()), "eroded_energy": s.eroded_energy,
            "eroded_mass_fraction": s.eroded_mass / float(s.M.sum()),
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
    dt_scale: float

    @classmethod
    def of(cls, case: Case, dt_scale: float) -> "Settings":
        ale = case["fem.mode"] == "ale"
        return cls(ale=ale, by_corners=case["fem.validity"] == "corners", eos=case.eos(), rho0=case.rho0,
                   q1=case["fem.bulk_q1"], q2=case["fem.bulk_q2"], qh=case["fem.hourglass_qh"],
                   viscosity=case["material.viscosity"], history_every=case["fem.history_every"],
                   radial_fixed=case["fem.uniaxial_strain"], wall_pulls=case["impact.wall"] == "bilateral",
                   erosion_ratio=case["fem.ale_erosion_dt_ratio"] if ale else 0.0,
                   max_energy_error=case["fem.max_energy_error"], courant=case["fem.courant"],
                   min_dt_ratio=case["fem.min_dt_ratio"], max_steps=case["fem.max_steps"], dt_scale=dt_scale)


@dataclasses.dataclass
class State:
    """Everything the loop carries from one step to the next, at the top of a step (t^n):
    the nodes and elements, the grid (a remesh replaces it), the geometry at x (derived, not
    checkpointed), the probes, the clock and the energy bookkeeping. A checkpoint is the
    fields of STATE_ARRAYS + STATE_NUMBERS."""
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
    hourglass_energy: float = 0.0
    contact_energy: float = 0.0   # kinetic energy the kinematic wall removes (inelastic node stops)
    remap_energy: float = 0.0     # what the ALE remap could not balance (reference_fem/ale.py)
    rezones: int = 0
    remeshes: int = 0
    wall_force: float = 0.0
    energy0: float | None = None
    kinetic: float = math.nan
    internal: float = math.nan
    eroded_energy: float = 0.0
    eroded_mass: float = 0.0
    transit0: float = math.inf
    geometry: tuple = ()          # element_geometry(x, conn): volume, dvdx, b, area, r_c, length, min_jac
    probe_table: "ProbeTable | None" = None   # of `probes` (derived; None after they move)
    body_table: "BodyTable" = dataclasses.field(default_factory=lambda: BodyTable())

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
        out = {k: getattr(self, k) for k in STATE_ARRAYS + STATE_NUMBERS
               if k not in ("probe_elements", "probe_weights", "pending_snapshots")}
        out["probe_elements"] = np.array([pp.element for pp in self.probes], dtype=np.int64)
        out["probe_weights"] = np.array([pp.weights for pp in self.probes]).reshape(len(self.probes), 4)
        out["pending_snapshots"] = np.array(times.pending, dtype=float)
        return out

    def set_grid(self, x, nr, nz, case):
        """A new grid of nr × nz elements over the nodes x (after a remesh, or on resume)."""
        self.nr, self.nz = nr, nz
        (self.conn, self.order, self.on_axis, self.node_start, self.node_elements,
         self.node_corners) = _grid_topology(x, nr, nz, case)


def _mesh_fields(case, mesh) -> dict:
    """The State fields of the case's own grid: connectivity, axis nodes, node → element
    lists and the probes."""
    nr, nz = mesh.shape
    conn = mesh.elements
    return dict(nr=nr, nz=nz, conn=conn, order=grid_order(nr, nz), on_axis=mesh.nodes[:, 0] <= 1e-12 * case.radius,
                **dict(zip(("node_start", "node_elements", "node_corners"), node_element_lists(conn, mesh.n_nodes))),
                probes=[ProbePoint(pr.name, pr.r, pr.z, mesh) for pr in case.probes])


def _initial_state(case, mesh, initial_nodes, rho0) -> State:
    x = (mesh.nodes if initial_nodes is None else np.asarray(initial_nodes, dtype=float)).copy()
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
    numbers = {k: float(st[k]) for k in ("t", "dt_prev", "dt_reference", "hourglass_energy", "contact_energy",
                                         "remap_energy", "wall_force", "energy0", "kinetic", "internal",
                                         "eroded_energy", "eroded_mass", "transit0", "dt_remesh_reference")}
    counts = {k: int(st[k]) for k in ("step", "rezones", "remeshes")}
    s = State(**arrays, **numbers, **counts, **_mesh_fields(case, mesh))
    if s.remeshes:
        s.set_grid(s.x, int(st["nr"]), int(st["nz"]), case)
    for pp, k, w in zip(s.probes, st["probe_elements"], st["probe_weights"]):
        pp.move_to(int(k), w, s.conn)
    s.probe_table = None
    s.update_geometry()
    return s


def rezone_if_due(s: State, case: Case, cfg: Settings):
    """ALE (design §5): erode what folded since the last step, then rezone and remap when the
    mesh degrades (the stable Δt fell below fem.ale_dt_ratio of its reference, or a corner's
    scaled Jacobian below fem.ale_min_quality), or remesh (reference_fem/remesh.py)."""
    volume, min_jac = s.geometry[0], s.geometry[6]
    if cfg.erosion_ratio > 0.0:
        # Before a rezone, which must not carry a folded element as a live one.
        folded = s.alive & ((min_jac if cfg.by_corners else volume) <= 0.0)
        if folded.any():
            s.eroded_energy, s.eroded_mass = _erode(folded, s.alive, s.E, s.E_before, s.V0, s.m_el, s.eroded_energy,
                                                    s.eroded_mass)
    if not (cfg.ale and s.step % case["fem.ale_check_every"] == 0 and s.step > 0 and (
            s.dt_prev < case["fem.ale_dt_ratio"] * s.dt_reference
            or min_scaled_jacobian(s.x, s.nr, s.nz, s.alive) < case["fem.ale_min_quality"])):
        return
    x, nr, nz = s.x, s.nr, s.nz
    smoothing = (case["fem.ale_sweeps"], case["fem.ale_min_quality"], case["fem.ale_surface"],
                 case["fem.ale_surface_height"])
    eroded = not s.alive.all()
    fixed = np.zeros(len(x), dtype=np.bool_)
    fixed[s.conn[~s.alive].ravel()] = True
    x_new = _rezoned(x, nr, nz, *smoothing, fixed, s.alive)
    U = s.E * s.V0
    # (A remesh would carry eroded elements into new ones: not with erosion.)
    if case["fem.ale_remesh"] and not eroded and (x_new is None
                                                  or s.dt_prev < case["fem.ale_remesh_dt_ratio"] * s.dt_remesh_reference):
        # Remesh: a new grid when the rezone cannot keep the old one, or the stable Δt has
        # fallen far below its value at the last.
        x_new, nr_new, nz_new = _remeshed(x, nr, nz, *smoothing)
        s.m_el, U, s.M, s.v_half, lost = overlap_remap(x, nr, nz, x_new, nr_new, nz_new, s.m_el, U, s.M, s.v_half,
                                                       x_new[:, 0] <= 1e-12 * case.radius,
                                                       x_new[:, 1] <= WALL_TOLERANCE)
        s.acc = interpolate_nodal(x, s.order, nr, nz, s.acc, x_new)
        s.set_grid(x_new, nr_new, nz_new, case)
        s.alive = np.ones(s.n_elements, dtype=np.bool_)
        s.remeshes += 1
        s.dt_remesh_reference = math.inf
    elif x_new is not None:
        # A nearly empty (cavitated) element can be emptied by the sum of its faces'
        # outflows even at first order: then the rezone moves half as far, and is skipped
        # this time if that does not help.
        for _ in range(4):
            remapped = remap(x, x_new, nr, nz, s.order, s.m_el, U, s.M, s.v_half, s.on_axis,
                             x[:, 1] <= WALL_TOLERANCE, s.alive)
            if (remapped[0] > 0.0).all() and (remapped[2] > 0.0).all():
                s.m_el, U, s.M, s.v_half, lost = remapped
                s.rezones += 1
                break
            x_new = x + 0.5 * (x_new - x)
        else:
            x_new = None
    if x_new is not None:
        s.remap_energy += lost
        for pp in s.probes:
            pp.follow(x, x_new, s.conn, s.nr, s.nz)
        s.probe_table = None
        s.x = x_new
        s.V0 = s.m_el / cfg.rho0
        s.E = s.E_before = U / s.V0
        s.update_geometry()
        s.dt_reference = math.inf   # the next step's Δt becomes the reference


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
    invalid = min_jac if cfg.by_corners else volume
    dead = None if alive.all() else ~alive
    if dead is None:
        rho = m_el / np.abs(volume)
    else:
        # An eroded element's volume may be ≤ 0: the EOS sees it at rest (ρ0, E = 0).
        rho = np.where(dead, rho0, m_el / np.where(dead, 1.0, np.abs(volume)))
        invalid = np.where(dead, math.inf, invalid)
    # E is per initial volume; the shared EOS takes e = E/ρ0 per mass.
    pressure_and_sound_speed(rho, E / rho0, cfg.eos, p, c)
    if dead is not None:
        p[dead], c[dead] = 0.0, 0.0
        rho[dead] = 0.0      # in the records: no material of the body there any more
        b[dead], dvdx[dead] = 0.0, 0.0   # a flattened element's gradients are not finite
    if invalid.min() <= 0.0:
        e_bad = int(np.argmin(invalid))
        loop.status = "element_inverted"
        what = (f"corner Jacobian {min_jac[e_bad]:.3g} cm^2" if cfg.by_corners
                else f"one-point volume {volume[e_bad]:.3g} cm^3")
        loop.message = (f"element {e_bad} inverted at t = {t:.6g} us (step {s.step}): {what}, "
                        f"nodes {conn[e_bad].tolist()} at {x[conn[e_bad]].round(5).tolist()}")
        # The state at the inversion stays in the records (velocity v^{n−1/2}).
        s.kinetic, s.internal = kinetic_energy(M, s.v_half), weighted_sum(E, V0)
        s.energy0 = s.kinetic + s.internal if s.energy0 is None else s.energy0
        writer.add_history(_history_row(t, x, s.v_half, p, rho, s.probes_now(), s.kinetic, s.internal,
                                        s.hourglass_energy, s.contact_energy, s.remap_energy, s.wall_force,
                                        s.eroded_energy, _body(x, alive, s.nr, s.nz, conn, m_el, s.body_table)))
        # The run's end: its final state is a snapshot, as at a complete run's t_end.
        if not writer.snapshots or writer.snapshots[-1][0] < t - TIME_EPS:
            _snapshot(writer, t, x, s.v_half, p, rho, conn, len(x), alive)
        return True
    # Rates, q and hourglass forces from v^n predicted with the last acceleration.
    v_pred = s.v_half + 0.5 * s.dt_prev * s.acc
    rates = strain_rates(v_pred, conn, b, r_c)
    vol_rate = volume_rate(v_pred, conn, dvdx) / (volume if dead is None else np.where(dead, 1.0, volume))
    if cfg.erosion_ratio > 0.0 and s.energy0 is not None:
        thin = alive & (element_transit_times(length, c, vol_rate, cfg.q1, cfg.q2) < cfg.erosion_ratio * s.transit0)
        if thin.any():
            s.eroded_energy, s.eroded_mass = _erode(thin, alive, E, s.E_before, V0, m_el, s.eroded_energy,
                                                    s.eroded_mass)
            dead = ~alive
            rho[dead] = 0.0
    if dead is not None:
        p[dead], c[dead], vol_rate[dead], rates[dead] = 0.0, 0.0, 0.0, 0.0
    q = bulk_viscosity(rho, length, c, vol_rate, cfg.q1, cfg.q2)
    hg_coef = hourglass_coefficient(cfg.qh, rho, c, r_c, area)
    if dead is not None:
        hg_coef[dead] = 0.0
    force, hg_power = nodal_forces(x, v_pred, conn, dvdx, p + q, b, volume, r_c, rates, cfg.viscosity, hg_coef,
                                   s.node_start, s.node_elements, s.node_corners)
    # Constraints act on the acceleration too, so v^n (records, kinetic energy) and the free
    # velocity below respect them: v_r = 0 on the axis (or everywhere in the uniaxial mode),
    # and a node resting on the wall is not pulled into it.
    s.acc, held = constrained_acceleration(force, M, x, s.on_axis, cfg.radial_fixed, cfg.wall_pulls)
    reaction = resting_reaction(force, M, held)
    v_now = s.v_half + 0.5 * s.dt_prev * s.acc   # v^n for the records (paper eq. 8)

    s.kinetic, s.internal = kinetic_energy(M, v_now), weighted_sum(E, V0)
    if s.energy0 is None:
        s.energy0 = (s.kinetic + s.internal + s.hourglass_energy + s.contact_energy + s.remap_energy
                     + s.eroded_energy)
        s.transit0 = stable_time_step(length, c, vol_rate, cfg.q1, cfg.q2)
    snap_now = times.snapshot_due(t)
    last = times.finished(t)
    if s.step % cfg.history_every == 0 or snap_now or last:
        writer.add_history(_history_row(t, x, v_now, p, rho, s.probes_now(), s.kinetic, s.internal, s.hourglass_energy,
                                        s.contact_energy, s.remap_energy, s.wall_force, s.eroded_energy,
                                        _body(x, alive, s.nr, s.nz, conn, m_el, s.body_table)))
    if snap_now:
        _snapshot(writer, t, x, v_now, p, rho, conn, len(x), alive)
        times.snapshot_taken()
    if (count_unsound(x, v_now, E, rho, p) if dead is None
            else count_unsound(x, v_now, E[alive], rho[alive], p[alive])):
        raise BlowUp(_diagnose(t, x, v_now, E, np.where(alive, rho, 1.0), p, conn))
    if s.eroded_mass > case["fem.ale_max_eroded_mass"] * M.sum():
        loop.status = "failed"
        loop.message = (f"eroded mass {s.eroded_mass / M.sum():.3%} of the total at t = {t:.6g} us (step {s.step}) "
                        f"exceeds fem.ale_max_eroded_mass = {case['fem.ale_max_eroded_mass']}")
        return True
    check_energy_drift(s.kinetic + s.internal + s.hourglass_energy + s.contact_energy + s.remap_energy
                       + s.eroded_energy, s.energy0, cfg.max_energy_error, "fem.max_energy_error", t,
                       lambda: _largest_energy_element(E, rho, p, x, conn))
    if last:
        return True

    dt = cfg.dt_scale * cfg.courant * stable_time_step(length, c, vol_rate, cfg.q1, cfg.q2)
    check_time_step(dt, cfg.dt_scale * cfg.courant * s.transit0, t, times.t_end, s.step, cfg.min_dt_ratio,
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
    s.wall_force = reaction + weighted_sum(M, wall_dv) / dt_mean
    # LS-DYNA reports this as sliding-interface energy: ½M(|v_free|² − |v|²) of the
    # constrained nodes, so the balance K + I + hourglass + contact is closed.
    s.contact_energy += kinetic_energy_removed(M, v_free, s.v_half)
    s.hourglass_energy += dt * float(hg_power.sum())
    work = viscous_work(rates, volume, cfg.viscosity, dt)
    x += dt * s.v_half
    volume_old = volume
    s.update_geometry()
    volume = s.geometry[0]
    s.E_before = E
    s.E = energy_update(E, V0, volume_old, volume, p, q,
                        m_el / volume if dead is None else np.where(dead, rho0, m_el / np.where(dead, 1.0, volume)),
                        work, cfg.eos)
    if dead is not None:
        s.E[dead] = 0.0
    s.t = t_next
    s.step += 1
    s.dt_prev = dt
    return False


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


class BodyTable:
    """The live elements face-connected to an axis element, and their nodes, for `_body`.
    They change only when an element is eroded (`alive` changes, in place) or the grid is
    remeshed (a new `conn`), so they are labelled again only then: labelling every row was a
    fifth of an ALE run once elements erode."""

    def __init__(self):
        self.conn = None     # the grid and the `alive` pattern the masks were labelled on
        self.alive = None
        self.masks = None

    def of(self, alive, nr, nz, conn, n_nodes):
        """(body element mask, body node mask), or None when no live element touches the axis."""
        if self.conn is not conn or not np.array_equal(self.alive, alive):
            self.conn, self.alive = conn, alive.copy()
            labels, _ = ndimage.label(alive.reshape(nr, nz))
            on_axis = np.unique(labels[0][labels[0] > 0])
            body = np.isin(labels.ravel(), on_axis)
            nodes = np.zeros(n_nodes, dtype=np.bool_)
            nodes[conn[body].ravel()] = True
            self.masks = (body, nodes) if body.any() else None
        return self.masks


def _body(x, alive, nr, nz, conn, m_el, table: BodyTable):
    """(largest r, largest z, detached mass fraction) of the body still connected to the
    axis (design §5 shape measures): the live elements face-connected to an axis element.
    Eroded elements count as detached; their mass stays on their nodes."""
    if alive.all():
        return float(x[:, 0].max()), float(x[:, 1].max()), 0.0
    masks = table.of(alive, nr, nz, conn, x.shape[0])
    if masks is None:
        return math.nan, math.nan, 1.0
    body, nodes = masks
    # (A max does not depend on the order of its terms: the nodes as a mask give the same.)
    return (float(x[nodes, 0].max()), float(x[nodes, 1].max()),
            1.0 - float(m_el[body].sum()) / float(m_el.sum()))


@njit(cache=True)
def probe_values(x, v, p, rho, element, nodes, weights, r0):
    """Per probe (its element, its 4 nodes and their weights): p, ρ, u_r, v_r, v_z, the
    history's probe columns in PROBE_QUANTITIES order. Each nodal mean is summed from 0.0 in
    node order, as numpy sums 4 terms, so the records do not depend on which computes them.
    An eroded element carries no pressure and holds no body: its probe's p and ρ are NaN
    (its motion, from the nodes, goes on)."""
    out = np.empty((element.shape[0], 5))
    for k in range(element.shape[0]):
        gone = rho[element[k]] == 0.0
        out[k, 0] = math.nan if gone else p[element[k]]
        out[k, 1] = math.nan if gone else rho[element[k]]
        r_now = 0.0
        vr = 0.0
        vz = 0.0
        for a in range(4):
            r_now += weights[k, a] * x[nodes[k, a], 0]
            vr += weights[k, a] * v[nodes[k, a], 0]
            vz += weights[k, a] * v[nodes[k, a], 1]
        out[k, 2] = r_now - r0[k]
        out[k, 3] = vr
        out[k, 4] = vz
    return out


class ProbeTable:
    """The probes' elements, nodes, weights and r0 as arrays, and their history columns, for
    `probe_values`. ALE moves the probes (`ProbePoint.move_to`), and whoever moves them
    drops the table (`State.probe_table = None`), so it is rebuilt at the next row."""

    def __init__(self, probes):
        n = len(probes)
        self.element = np.array([pp.element for pp in probes], dtype=np.int64)
        self.nodes = np.array([pp.nodes for pp in probes], dtype=np.int64).reshape(n, 4)
        self.weights = np.array([pp.weights for pp in probes], dtype=float).reshape(n, 4)
        self.r0 = np.array([pp.r0 for pp in probes], dtype=float)
        self.columns = [f"{pp.name}.{q}" for pp in probes for q in PROBE_QUANTITIES]


def _history_row(t, x, v, p, rho, table: ProbeTable, kinetic, internal, hourglass, contact, remap_energy,
                 wall_force, eroded_energy, body):
    values = probe_values(x, v, p, rho, table.element, table.nodes, table.weights, table.r0)
    row = {"t": t}
    row.update(zip(table.columns, values.ravel().tolist()))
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
