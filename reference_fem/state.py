"""The FEM run's state (design §5): the nodes and elements it carries from one step to the
next, the energy ledger that closes its balance, and the checkpoint that holds both. The
geometry is a function of x and is recomputed on resume; ALE changes element and nodal
masses, the grid and the probes, so they are state too."""
from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from impact.ensemble import perturbed
from impact.reading import check_state, StateField
from impact.schedule import OutputTimes

from .forces import node_element_lists
from .grid import BodyTable, grid_order, grid_topology
from .operators import element_geometry
from .probes import ProbePoint, ProbeTable, bottom_layer


class ElementGeometry(NamedTuple):
    """Per element, of the nodes' x (reference_fem/operators.py: element_geometry, in its order)."""
    volume: np.ndarray        # V (Pappus: 2π r_c A)
    dvdx: np.ndarray          # ∂V/∂x_a (E, 4, 2)
    b: np.ndarray             # the uniform-gradient b_a (E, 4, 2)
    area: np.ndarray          # A
    r_c: np.ndarray           # centroid radius (the nodes' mean)
    length: np.ndarray        # the time-step length l
    min_jac: np.ndarray       # the smallest corner Jacobian


# Every entry of a FEM checkpoint, declared once (design §10): how the state holds it — an
# array of the state (ARRAY, copied when read: the loop changes some in place), a float or an
# integer number of it (FLOAT, INT), a number of its energy ledger (LEDGER), the grid's size
# (GRID: a remesh may have changed it), the probes' elements and weights (PROBES: ALE moves
# them), or the snapshot times still to take (TIMES) — and what a sound checkpoint holds there
# (a StateField, or None where any value is sound: a reference that is +inf until its first
# step). The geometry is a function of x and is recomputed on resume. The writer
# (State.checkpoint), the reader (resumed_state) and the validation (check_checkpoint) all read
# this table.
ARRAY, FLOAT, INT, LEDGER, GRID, PROBES, TIMES = "array", "float", "int", "ledger", "grid", "probes", "times"
# The largest grid a checkpoint may name (elements a side): beyond any machine's memory.
MAX_GRID_SIDE = 1 << 16


def checkpoint_table(nr: int = 1, nz: int = 1, n_probes: int = 0) -> dict:
    """{entry: (kind, StateField or None)} of a checkpoint of an nr × nz grid with `n_probes`
    probes, in the order the checkpoint is written."""
    n_el, n_nodes = nr * nz, (nr + 1) * (nz + 1)
    nodal, element = StateField("f", (n_nodes, 2)), StateField("f", (n_el,))
    positive = StateField("f", (n_el,), positive=True)
    number = StateField("f")
    return {
        "x": (ARRAY, nodal), "v_half": (ARRAY, nodal), "acc": (ARRAY, nodal), "E": (ARRAY, element),
        "m_el": (ARRAY, positive), "V0": (ARRAY, positive), "M": (ARRAY, StateField("f", (n_nodes,), positive=True)),
        "alive": (ARRAY, StateField("b", (n_el,))), "E_before": (ARRAY, element),
        "t": (FLOAT, number), "step": (INT, StateField("i", (), 1, None)),
        "dt_prev": (FLOAT, StateField("f", positive=True)), "dt_reference": (FLOAT, None),
        "hourglass_energy": (LEDGER, number), "contact_energy": (LEDGER, number), "remap_energy": (LEDGER, number),
        "rezones": (INT, StateField("i", (), 0, None)), "wall_force": (LEDGER, number), "energy0": (LEDGER, number),
        "kinetic": (LEDGER, number), "internal": (LEDGER, number),
        "nr": (GRID, StateField("i", (), 1, MAX_GRID_SIDE)), "nz": (GRID, StateField("i", (), 1, MAX_GRID_SIDE)),
        "remeshes": (INT, StateField("i", (), 0, None)), "dt_remesh_reference": (FLOAT, None),
        "eroded_energy": (LEDGER, number), "eroded_mass": (LEDGER, number), "transit0": (FLOAT, None),
        "probe_elements": (PROBES, StateField("i", (n_probes,), 0, n_el)),
        "probe_weights": (PROBES, StateField("f", (n_probes, 4))),
        "pending_snapshots": (TIMES, StateField("f", (None,))),
    }


def check_checkpoint(n_probes: int, st: dict, where):
    """RecordError unless `st` is a checkpoint of a run with `n_probes` probes
    (impact.reading.check_state, checkpoint_table): its grid (nr × nz elements, (nr+1)(nz+1)
    nodes, a remesh may have changed it) sizes every array, and the probes' elements lie in it."""
    grid = {k: field for k, (kind, field) in checkpoint_table().items() if kind == GRID}
    check_state(st, grid, where)
    table = checkpoint_table(int(st["nr"]), int(st["nz"]), n_probes)
    check_state(st, {k: field for k, (kind, field) in table.items() if field is not None and kind != GRID}, where)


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
    checkpoint is its fields as checkpoint_table declares them (the ledger's among them)."""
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
    probes: list                # the case's probes, then the bottom layer's tracers (probes.py)
    t: float = 0.0
    step: int = 0
    dt_prev: float = 0.0
    dt_reference: float = math.inf         # ALE: the stable Δt after the last rezone (or the first step)
    dt_remesh_reference: float = math.inf  # ALE: the stable Δt after the last remesh (or the first step)
    rezones: int = 0
    remeshes: int = 0
    transit0: float = math.inf
    geometry: "ElementGeometry | tuple" = ()     # of x: ElementGeometry(*element_geometry(x, conn))
    probe_table: "ProbeTable | None" = None   # of `probes` (derived; None after they move)
    body_table: "BodyTable" = dataclasses.field(default_factory=lambda: BodyTable())
    ledger: Ledger = dataclasses.field(default_factory=Ledger)

    @property
    def n_elements(self) -> int:
        return self.nr * self.nz

    def update_geometry(self):
        self.geometry = ElementGeometry(*element_geometry(self.x, self.conn))

    def probes_now(self) -> "ProbeTable":
        if self.probe_table is None:
            self.probe_table = ProbeTable(self.probes)
        return self.probe_table

    def checkpoint(self, times: OutputTimes) -> dict:
        """The state as checkpoint_table declares it."""
        out = {}
        for k, (kind, _) in checkpoint_table().items():
            if kind in (ARRAY, FLOAT, INT, GRID):
                out[k] = getattr(self, k)
            elif kind == LEDGER:
                out[k] = getattr(self.ledger, k)
            elif kind == TIMES:
                out[k] = np.array(times.pending, dtype=float)
        out["probe_elements"] = np.array([pp.element for pp in self.probes], dtype=np.int64)
        out["probe_weights"] = np.array([pp.weights for pp in self.probes]).reshape(len(self.probes), 4)
        return {k: out[k] for k in checkpoint_table()}      # in the table's order

    def set_grid(self, x, nr, nz, case):
        """A new grid of nr × nz elements over the nodes x (after a remesh, or on resume)."""
        self.nr, self.nz = nr, nz
        (self.conn, self.order, self.on_axis, self.node_start, self.node_elements,
         self.node_corners) = grid_topology(x, nr, nz, case.radius)


def mesh_fields(case, mesh) -> dict:
    """The State fields of the case's own grid: connectivity, axis nodes, node → element
    lists and the probes (the case's and the bottom layer's)."""
    nr, nz = mesh.shape
    conn = mesh.elements
    return dict(nr=nr, nz=nz, conn=conn, order=grid_order(nr, nz), on_axis=mesh.nodes[:, 0] <= 1e-12 * case.radius,
                **dict(zip(("node_start", "node_elements", "node_corners"), node_element_lists(conn, mesh.n_nodes))),
                probes=[ProbePoint(pr.name, pr.r, pr.z, mesh) for pr in case.probes] + bottom_layer(mesh))


def initial_state(case, mesh, rho0) -> State:
    """The state at t = 0: the mesh's nodes moving at the impact velocity, at rest inside. An
    ensemble member's nodes start moved by its perturbation (impact/ensemble.py), except r on
    the axis and z on the wall; the element masses are those of the moved nodes."""
    held = np.column_stack([mesh.nodes[:, 0] <= 1e-12 * case.radius, mesh.nodes[:, 1] <= 1e-12 * case.height])
    x = perturbed(mesh.nodes, min(mesh.element_size), case["ensemble.member"], case["ensemble.perturbation"], held)
    return state_from_nodes(case, mesh, x, rho0)


def state_from_nodes(case, mesh, x, rho0) -> State:
    """The state at t = 0 over the nodes x of the mesh's grid (element masses from their
    volumes at x, the nodal masses the mesh's own)."""
    n_nodes, n_el = mesh.n_nodes, mesh.n_elements
    geometry = ElementGeometry(*element_geometry(x, mesh.elements))
    V0 = geometry.volume.copy()
    v_half = np.zeros((n_nodes, 2))
    v_half[:, 1] = -case.velocity
    E = np.full(n_el, case["material.eos.E0"])
    return State(x=x, v_half=v_half, acc=np.zeros((n_nodes, 2)), E=E, E_before=E, m_el=rho0 * V0, V0=V0,
                 M=mesh.lumped_mass.copy(), alive=np.ones(n_el, dtype=np.bool_), geometry=geometry,
                 **mesh_fields(case, mesh))


def resumed_state(case, mesh, st) -> State:
    """The state of a checkpoint (checkpoint_table; arrays copied: the loop changes some in place)."""
    table = checkpoint_table()
    arrays = {k: st[k].copy() for k, (kind, _) in table.items() if kind == ARRAY}
    numbers = {k: float(st[k]) for k, (kind, _) in table.items() if kind == FLOAT}
    ledger = Ledger(**{k: float(st[k]) for k, (kind, _) in table.items() if kind == LEDGER})
    counts = {k: int(st[k]) for k, (kind, _) in table.items() if kind == INT}
    s = State(**arrays, **numbers, **counts, **mesh_fields(case, mesh), ledger=ledger)
    if s.remeshes:
        s.set_grid(s.x, int(st["nr"]), int(st["nz"]), case)
    for pp, k, w in zip(s.probes, st["probe_elements"], st["probe_weights"]):
        pp.move_to(int(k), w, s.conn)
    s.probe_table = None
    s.update_geometry()
    return s
