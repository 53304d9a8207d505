"""The SPH run's state (design §3, §10): the particles, their Verlet list, the clock and
the energy bookkeeping that a step carries to the next, and the checkpoint that holds them
so that a resumed run repeats the uninterrupted one bit for bit."""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from impact.case import Case
from impact.contract import RecordError
from impact.ensemble import perturbed
from impact.reading import check_state, StateField
from impact.schedule import OutputTimes

from .layout import Layout
from .rates import default_chunks
from .tracers import RING_TRACERS, initial_tracers


# Every entry of an SPH checkpoint, declared once (design §10): how the state holds it — an
# array (ARRAY), a float or an integer number (FLOAT, INT), one of the connected body's three
# numbers (BODY), or the snapshot times still to take (TIMES, from the run's OutputTimes) —
# and what a sound checkpoint holds there (a StateField, whose shapes the run's sizes fill in).
# With it a resumed run repeats the uninterrupted one bit for bit (the Verlet list and the
# pair-block count included, as they fix the order of sums). The writer (State.checkpoint),
# the reader (State.from_checkpoint) and the validation (state_fields) all read this table.
ARRAY, FLOAT, INT, BODY, TIMES = "array", "float", "int", "body", "times"
# Arrays the loop changes in place, copied when read (the others it replaces).
COPIED_ON_READ = ("tracer_x",)


def checkpoint_table(n: int = 0, n_tracers: int = 0, n_src: int = 0) -> dict:
    """{entry: (kind, StateField)} of a checkpoint of `n` particles, `n_tracers` tracers and
    `n_src` wall images; in the order the checkpoint is written."""
    vec, scalar = StateField("f", (n, 3)), StateField("f", (n,))
    positive = StateField("f", (n,), positive=True)
    number = StateField("f")
    return {
        "x": (ARRAY, vec), "v_half": (ARRAY, vec), "m": (ARRAY, positive), "rho": (ARRAY, positive),
        "e": (ARRAY, scalar), "h": (ARRAY, positive), "alpha": (ARRAY, scalar), "balsara": (ARRAY, scalar),
        "acc": (ARRAY, vec), "particle_id": (ARRAY, StateField("i", (n,), 0, n)),
        "position_of": (ARRAY, StateField("i", (n,), 0, n)), "x_build": (ARRAY, vec), "h_build": (ARRAY, positive),
        "src": (ARRAY, StateField("i", (None,), 0, n)), "start": (ARRAY, StateField("i", (n + 1,), 0, None)),
        "index": (ARRAY, StateField("i", (None,), 0, n + n_src)),
        "tracer_x": (ARRAY, StateField("f", (n_tracers, 3))),
        "tracer_start": (ARRAY, StateField("i", (n_tracers + 1,), 0, None)),
        "tracer_index": (ARRAY, StateField("i", (None,), 0, n + n_src)),
        "t": (FLOAT, number), "step": (INT, StateField("i", (), 1, None)),
        "dt_prev": (FLOAT, StateField("f", positive=True)), "n_builds": (INT, StateField("i", (), 1, None)),
        "expected_pairs": (INT, StateField("i", (), 0, None)), "energy0": (FLOAT, number),
        "dt_min": (FLOAT, number), "dt_max": (FLOAT, number), "n_chunks": (INT, StateField("i", (), 1, 1 << 16)),
        "kinetic": (FLOAT, number), "internal": (FLOAT, number), "contact_energy": (FLOAT, number),
        "wall_stop_force": (FLOAT, number), "dt_first": (FLOAT, number),
        "pending_snapshots": (TIMES, StateField("f", (None,))),
        "body_radius": (BODY, number), "body_height": (BODY, number), "body_detached": (BODY, number),
    }


def _n_src(st) -> int:
    return st["src"].shape[0] if "src" in st and st["src"].ndim == 1 else 0


def state_fields(n: int, n_tracers: int, st: dict, table=checkpoint_table) -> dict:
    """What a checkpoint of a run of `n` particles and `n_tracers` tracers must hold
    (impact.reading.check_state): every entry of `table` with its shape, the indices within
    the arrays they index."""
    return {k: field for k, (_, field) in table(n, n_tracers, _n_src(st)).items()}


def read_checkpoint_fields(st, table=checkpoint_table) -> dict:
    """The state's fields from a (checked) checkpoint, by the table's kinds."""
    out = {}
    for k, (kind, _) in table().items():
        if kind == ARRAY:
            out[k] = st[k].copy() if k in COPIED_ON_READ else st[k]
        elif kind == FLOAT:
            out[k] = float(st[k])
        elif kind == INT:
            out[k] = int(st[k])
    out["body"] = tuple(float(st[k]) for k, (kind, _) in table().items() if kind == BODY)
    return out


def write_checkpoint_fields(state, times: OutputTimes, table=checkpoint_table) -> dict:
    """The checkpoint of `state`, in the table's order."""
    out, body = {}, iter(state.body)
    for k, (kind, _) in table().items():
        if kind == TIMES:
            out[k] = np.array(times.pending, dtype=float)
        elif kind == BODY:
            out[k] = next(body)
        else:
            out[k] = getattr(state, k)
    return out


def check_checkpoint(n: int, n_tracers: int, st: dict, where, table=checkpoint_table):
    """RecordError unless `st` is a checkpoint of a run of `n` particles and `n_tracers`
    tracers: every entry of `table` (a geometry's own, sph/rz_run.py), and neighbour lists
    whose `start` rises from 0 to at most the length of their `index` (what a kernel reads of it)."""
    check_state(st, state_fields(n, n_tracers, st, table), where)
    for start_key, index_key in (("start", "index"), ("tracer_start", "tracer_index")):
        start, index = st[start_key], st[index_key]
        if start[0] != 0 or (np.diff(start) < 0).any() or start[-1] > len(index):
            raise RecordError(f"{where}: damaged or foreign checkpoint: {start_key!r} is not a neighbour list over "
                              f"{index_key!r}; the record was left as it is")


@dataclasses.dataclass
class State:
    """Everything the loop carries from one step to the next, at the top of a step (t^n):
    the particles (stored in cell order; `particle_id` maps storage to layout order and
    `position_of` back), the Verlet list and its reference state, the clock and the energy
    bookkeeping. A checkpoint is this object's fields as checkpoint_table declares them."""
    x: np.ndarray
    v_half: np.ndarray       # v^{n−1/2}
    m: np.ndarray
    rho: np.ndarray
    e: np.ndarray            # specific internal energy
    h: np.ndarray
    alpha: np.ndarray
    balsara: np.ndarray
    acc: np.ndarray          # a^{n−1}, for the predicted v^n
    particle_id: np.ndarray
    position_of: np.ndarray
    tracer_x: np.ndarray     # the probes' tracers (sph/tracers.py), moved with the flow
    x_build: np.ndarray | None = None
    h_build: np.ndarray | None = None
    src: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    start: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    index: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    tracer_start: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(1, dtype=np.int64))
    tracer_index: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    t: float = 0.0
    step: int = 0
    dt_prev: float = 0.0
    n_builds: int = 0
    expected_pairs: int = 0  # the last list's length: room for the next one-pass search
    energy0: float | None = None
    dt_min: float = math.inf
    dt_max: float = 0.0
    dt_first: float = 0.0    # the first step's Δt: the time-step collapse check's reference
    # Pair blocks per kernel call: one per thread. The sums depend on this number (not on
    # thread timing), so a run is bitwise reproducible on the same machine and threads.
    n_chunks: int = 1
    kinetic: float = math.nan
    internal: float = math.nan
    contact_energy: float = 0.0   # kinetic energy the wall removes when it stops a particle (design §4)
    wall_stop_force: float = 0.0  # Σ m Δv_z/Δt of the last step's stops, part of wall.force
    body: tuple | None = None     # (radius, height, detached mass) of the body connected to the axis

    @classmethod
    def initial(cls, case: Case, layout: Layout, h0: float, alpha0: float, ring_tracers: int = RING_TRACERS) -> "State":
        n = layout.n
        v_half = np.zeros((n, 3))
        v_half[:, 2] = -case.velocity
        rho0 = case.rho0
        # An ensemble member's particles start moved by its perturbation (impact/ensemble.py);
        # in r–z the plane's y = 0 and an axis particle's r = 0 stay.
        x = layout.position
        held = None
        if case["sph.geometry"] == "axisymmetric":
            held = np.zeros(x.shape, dtype=bool)
            held[:, 1] = True
            held[:, 0] = x[:, 0] == 0.0
        x = perturbed(x, layout.spacing, case["ensemble.member"], case["ensemble.perturbation"], held)
        return cls(x=x, v_half=v_half, m=layout.mass, rho=np.full(n, rho0),
                   e=np.full(n, case["material.eos.E0"] / rho0), h=np.full(n, h0),
                   # With the switch, α starts at its maximum: the impact is a shock along the whole wall
                   # (alpha0 is Settings.alpha_max: sph.av_alpha, δ-SPH's sph.delta_alpha, or 0 with the Riemann solver).
                   alpha=np.full(n, alpha0),
                   balsara=np.ones(n),   # f = 1 at the start: the impact compresses the whole bottom face
                   acc=np.zeros((n, 3)), particle_id=np.arange(n, dtype=np.int64),
                   position_of=np.arange(n, dtype=np.int64), tracer_x=initial_tracers(case.probes, ring_tracers)[0],
                   n_chunks=default_chunks())

    @classmethod
    def from_checkpoint(cls, st) -> "State":
        return cls(**read_checkpoint_fields(st))

    def checkpoint(self, times: OutputTimes) -> dict:
        """The state as checkpoint_table declares it."""
        return write_checkpoint_fields(self, times)
