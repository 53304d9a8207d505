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


# The state a checkpoint holds: with it, a resumed run repeats the uninterrupted one bit for
# bit (the Verlet list and the pair-block count included, as they fix the order of sums).
STATE_ARRAYS = ("x", "v_half", "m", "rho", "e", "h", "alpha", "balsara", "acc", "particle_id", "position_of",
                "x_build", "h_build", "src", "start", "index", "pending_snapshots", "tracer_x", "tracer_start",
                "tracer_index")
STATE_NUMBERS = ("t", "step", "dt_prev", "n_builds", "expected_pairs", "energy0", "dt_min", "dt_max",
                 "n_chunks", "kinetic", "internal", "contact_energy", "wall_stop_force", "body_radius",
                 "body_height", "body_detached", "dt_first")


def state_fields(n: int, n_tracers: int, st: dict) -> dict:
    """What a checkpoint of a run of `n` particles and `n_tracers` tracers must hold
    (impact.records.check_state): every array of STATE_ARRAYS with its shape, the indices
    within the arrays they index."""
    n_src = st["src"].shape[0] if "src" in st and st["src"].ndim == 1 else 0
    vec, scalar = StateField("f", (n, 3)), StateField("f", (n,))
    positive = StateField("f", (n,), positive=True)
    fields = {"x": vec, "v_half": vec, "acc": vec, "x_build": vec, "m": positive, "rho": positive, "e": scalar,
              "h": positive, "alpha": scalar, "balsara": scalar, "h_build": positive,
              "particle_id": StateField("i", (n,), 0, n), "position_of": StateField("i", (n,), 0, n),
              "src": StateField("i", (None,), 0, n), "start": StateField("i", (n + 1,), 0, None),
              "index": StateField("i", (None,), 0, n + n_src), "pending_snapshots": StateField("f", (None,)),
              "tracer_x": StateField("f", (n_tracers, 3)), "tracer_start": StateField("i", (n_tracers + 1,), 0, None),
              "tracer_index": StateField("i", (None,), 0, n + n_src),
              "step": StateField("i", (), 1, None), "n_chunks": StateField("i", (), 1, 1 << 16),
              "n_builds": StateField("i", (), 1, None), "expected_pairs": StateField("i", (), 0, None)}
    fields["dt_prev"] = StateField("f", positive=True)
    fields.update({k: StateField("f") for k in STATE_NUMBERS if k not in fields})
    return fields


def check_checkpoint(n: int, n_tracers: int, st: dict, where, extra_fields=None):
    """RecordError unless `st` is a checkpoint of a run of `n` particles and `n_tracers`
    tracers: `state_fields` (and `extra_fields`, a geometry's own), and neighbour lists whose
    `start` rises from 0 to at most the length of their `index` (what a kernel reads of it)."""
    check_state(st, {**state_fields(n, n_tracers, st), **(extra_fields or {})}, where)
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
    bookkeeping. A checkpoint is this object's fields (STATE_ARRAYS + STATE_NUMBERS)."""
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
        arrays = {k: st[k].copy() if k == "tracer_x" else st[k] for k in STATE_ARRAYS if k != "pending_snapshots"}
        numbers = {k: float(st[k]) for k in ("t", "dt_prev", "energy0", "dt_min", "dt_max", "kinetic", "internal",
                                             "contact_energy", "wall_stop_force", "dt_first")}
        counts = {k: int(st[k]) for k in ("step", "n_builds", "expected_pairs", "n_chunks")}
        body = tuple(float(st[k]) for k in ("body_radius", "body_height", "body_detached"))
        return cls(**arrays, **numbers, **counts, body=body)

    def checkpoint(self, times: OutputTimes) -> dict:
        """The state keyed as STATE_ARRAYS + STATE_NUMBERS."""
        out = {k: getattr(self, k) for k in STATE_ARRAYS + STATE_NUMBERS
               if k not in ("pending_snapshots", "body_radius", "body_height", "body_detached")}
        out["pending_snapshots"] = np.array(times.pending, dtype=float)
        out["body_radius"], out["body_height"], out["body_detached"] = self.body
        return out
