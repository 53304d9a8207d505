"""The SPH run: case → particles → time loop → run record (design §3, §4).

One step, from t^n (x^n, v^{n−1/2}, ρ^n, e^n, h^n):
  1. EOS: p^n, c^n from ρ^n, e^n (impact.eos);
  2. wall ghosts and the neighbour list at x^n;
  3. a^n from the momentum equation; v^n for the records; history/snapshot at t^n;
  4. Δt^{n+1/2} by CFL; v^{n+1/2} by the central difference;
  5. ρ̇, ė, ḣ from v^{n+1/2}; x, ρ, e, h advance to t^{n+1}.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
from numba import njit, prange

from impact.case import Case
from impact.contract import PROBE_QUANTITIES, RecordError
from impact.driver import drive
from impact.eos import pressure_and_sound_speed
from impact.interrupt import BlowUp, check_energy_drift, check_time_step
from impact.reading import check_state, StateField
from impact.schedule import OutputTimes

from .body import body_extent, connected_body
from .diagnose import diagnose, largest_energy_particle
from .integrate import cfl_time_step, energy_update, kinetic_and_internal_energy
from .kernels import KERNEL_IDS, SUPPORT
from .layout import Layout, build_layout
from .neighbours import build_cells, neighbour_list
from .rates import (balsara_factor, continuity_and_heating_rates, default_chunks, momentum_rate,
                    smoothing_length_rate, summation_density, viscosity_switch_rate)
from .tracers import RING_TRACERS, advance_tracers, initial_tracers, interpolate_at_tracers, probe_values, tracer_candidates
from .wall import drift, mirror_sources, mirrored_velocity, stop_at_wall, unilateral_wall_rate, with_ghosts

@njit(cache=True, parallel=True)
def verlet_drift(x, x_build, h, h_build):
    """Largest displacement plus largest growth of h since the neighbour list was built."""
    moved = 0.0
    grown = 0.0
    for i in prange(h.shape[0]):   # max is exact: the parallel result is the serial one
        d = (x[i, 0] - x_build[i, 0]) ** 2 + (x[i, 1] - x_build[i, 1]) ** 2 + (x[i, 2] - x_build[i, 2]) ** 2
        moved = max(moved, d)
        grown = max(grown, h[i] - h_build[i])
    return math.sqrt(moved) + grown


def _step_setter(h, c, mu_max, acc, alpha, beta, x, particle_id):
    """The particle whose CFL or force condition (sph.integrate.cfl_time_step) sets the step,
    as words: the time-step collapse check's culprit."""
    signal = c + 1.2 * (alpha * c + beta * mu_max)
    a = np.sqrt((acc * acc).sum(axis=1))
    with np.errstate(divide="ignore", invalid="ignore"):
        dt_cfl = np.where(signal > 0, h / signal, np.inf)
        dt_force = np.where(a > 0, np.sqrt(h / np.where(a > 0, a, 1.0)), np.inf)
    per = np.minimum(dt_cfl, dt_force)
    i = int(np.nanargmin(np.where(np.isnan(per), -np.inf, per)))
    which = "CFL (h / signal speed)" if dt_cfl[i] <= dt_force[i] else "force (sqrt(h/|a|))"
    return (f"the step is set by particle {particle_id[i]} ({which} condition): x = {x[i].tolist()}, h = {h[i]:.6g}, "
            f"c = {c[i]:.6g}, max |mu| = {mu_max[i]:.6g}, |a| = {a[i]:.6g}")


@dataclasses.dataclass
class Settings:
    """What the loop reads from the case, resolved once: the model and the numerical choices."""
    kernel_id: int
    alpha_max: float
    alpha_min: float
    beta_max: float
    eta2: float
    av_decay: float
    switch: bool            # Morris–Monaghan evolves α per particle
    limiter: bool           # Balsara multiplies α and β by the shear limiter f
    wall_pulls: bool        # impact.wall = "bilateral"
    viscosity: float
    variable_h: bool
    use_summation: bool
    eos: object
    courant: float
    history_every: int
    body_every: int
    h0: float
    skin: float
    max_energy_error: float
    min_dt_ratio: float
    max_steps: int

    @classmethod
    def of(cls, case: Case, h0: float) -> "Settings":
        alpha_max = case["sph.av_alpha"]
        return cls(kernel_id=KERNEL_IDS[case["sph.kernel"]], alpha_max=alpha_max,
                   alpha_min=min(case["sph.av_alpha_min"], alpha_max), beta_max=case["sph.av_beta"],
                   eta2=case["sph.av_eta2"], av_decay=case["sph.av_decay"],
                   switch=case["sph.av_switch"] in ("morris_monaghan", "morris_monaghan_balsara"),
                   limiter=case["sph.av_switch"] in ("balsara", "morris_monaghan_balsara"),
                   wall_pulls=case["impact.wall"] == "bilateral", viscosity=case["material.viscosity"],
                   variable_h=case["sph.variable_h"], use_summation=case["sph.density"] == "summation",
                   eos=case.eos(), courant=case["sph.courant"], history_every=case["sph.history_every"],
                   body_every=case["sph.body_every"], h0=h0, skin=case["sph.neighbour_skin"] * h0,
                   max_energy_error=case["sph.max_energy_error"], min_dt_ratio=case["sph.min_dt_ratio"],
                   max_steps=case["sph.max_steps"])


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
    fields = {"x": vec, "v_half": vec, "acc": vec, "x_build": vec, "m": scalar, "rho": scalar, "e": scalar,
              "h": scalar, "alpha": scalar, "balsara": scalar, "h_build": scalar,
              "particle_id": StateField("i", (n,), 0, n), "position_of": StateField("i", (n,), 0, n),
              "src": StateField("i", (None,), 0, n), "start": StateField("i", (n + 1,), 0, None),
              "index": StateField("i", (None,), 0, n + n_src), "pending_snapshots": StateField("f", (None,)),
              "tracer_x": StateField("f", (n_tracers, 3)), "tracer_start": StateField("i", (n_tracers + 1,), 0, None),
              "tracer_index": StateField("i", (None,), 0, n + n_src),
              "step": StateField("i", (), 1, None), "n_chunks": StateField("i", (), 1, 1 << 16),
              "n_builds": StateField("i", (), 1, None), "expected_pairs": StateField("i", (), 0, None)}
    fields.update({k: StateField("f") for k in STATE_NUMBERS if k not in fields})
    return fields


def check_checkpoint(n: int, n_tracers: int, st: dict, where):
    """RecordError unless `st` is a checkpoint of a run of `n` particles and `n_tracers`
    tracers: `state_fields`, and neighbour lists whose `start` rises from 0 to at most the
    length of their `index` (what a kernel reads of it)."""
    check_state(st, state_fields(n, n_tracers, st), where)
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
    def initial(cls, case: Case, layout: Layout, h0: float) -> "State":
        n = layout.n
        v_half = np.zeros((n, 3))
        v_half[:, 2] = -case.velocity
        rho0 = case.rho0
        return cls(x=layout.position.copy(), v_half=v_half, m=layout.mass, rho=np.full(n, rho0),
                   e=np.full(n, case["material.eos.E0"] / rho0), h=np.full(n, h0),
                   # With the switch, α starts at its maximum: the impact is a shock along the whole wall.
                   alpha=np.full(n, case["sph.av_alpha"]),
                   balsara=np.ones(n),   # f = 1 at the start: the impact compresses the whole bottom face
                   acc=np.zeros((n, 3)), particle_id=np.arange(n, dtype=np.int64),
                   position_of=np.arange(n, dtype=np.int64), tracer_x=initial_tracers(case.probes)[0],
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


def rebuild_neighbours_if_due(s: State, cfg: Settings):
    """Verlet list: pairs within h_I + h_J + skin at the last build stay complete while
    2(largest displacement + largest growth of h) < skin; else re-sort the particles in cell
    order (neighbours close in memory) and note that the list must be rebuilt. Returns
    (rebuild, reach)."""
    rebuild = s.x_build is None or 2.0 * verlet_drift(s.x, s.x_build, s.h, s.h_build) >= cfg.skin
    if not rebuild:
        return False, None
    reach = SUPPORT * float(s.h.max()) + cfg.skin
    # The cells are those of the list (particles and their wall images), which lets the
    # neighbour search skip every earlier cell's particles. (A Z-order curve over finer
    # cells made the momentum pass 1.2x faster on its own data, but the whole time loop
    # 10-14 % slower, at 1472 and 93k particles; the search cannot skip on that order.)
    images = s.x[mirror_sources(s.x, reach)] * np.array([1.0, 1.0, -1.0])
    order = build_cells(np.concatenate((s.x, images)), reach)[3]
    perm = order[order < s.x.shape[0]]
    for name in ("x", "v_half", "m", "rho", "e", "h", "alpha", "balsara", "acc", "particle_id"):
        setattr(s, name, getattr(s, name)[perm])
    s.position_of = np.empty_like(s.position_of)
    s.position_of[s.particle_id] = np.arange(s.x.shape[0])
    s.src = mirror_sources(s.x, reach)
    s.x_build, s.h_build = s.x.copy(), s.h.copy()
    s.n_builds += 1
    return True, reach


def step(s: State, cfg: Settings, p, c, times: OutputTimes, writer, probe_table, shaped_by_end=None) -> bool:
    """One step of the module docstring from t^n to t^{n+1}; the records of t^n are written
    on the way. Returns True, without advancing, when t^n is the last time. `shaped_by_end()`
    is called when the end time shortens this step's Δt, before any array of the step's top
    state is changed in place (x, v, h and α are, below)."""
    n = s.x.shape[0]
    # (No BLAS in this loop: OpenBLAS threads spin after each call and take the cores the
    # Numba kernels need.)
    rebuild, reach = rebuild_neighbours_if_due(s, cfg)
    pressure_and_sound_speed(s.rho, s.e, cfg.eos, p, c)
    # Velocities at t^n for the forces, predicted with the previous acceleration.
    v_pred = s.v_half + 0.5 * s.dt_prev * s.acc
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
    s.acc, wall_az, mu_max = momentum_rate(xg, vg, mg, rhog, pg, cg, hg, n, s.start, s.index, cfg.kernel_id,
                                           alpha_g, beta_g, cfg.eta2, cfg.viscosity, s.n_chunks, cfg.wall_pulls)
    v_now = s.v_half + 0.5 * s.dt_prev * s.acc

    t = s.t
    snap_now = times.snapshot_due(t)
    last = times.finished(t)
    s.kinetic, s.internal = kinetic_and_internal_energy(s.m, v_now, s.e)
    if s.energy0 is None:
        s.energy0 = s.kinetic + s.internal
    if s.step % cfg.history_every == 0 or snap_now or last:
        # The connected body is a union over every pair: refreshed every body_every steps.
        if s.body is None or s.step % cfg.body_every == 0 or snap_now or last:
            s.body = connected_body(s.x, s.h, s.m, s.start, s.index, SUPPORT)
        # The probes at their tracers, from the state at t^n (v^n, its wall images mirrored).
        at_tracers = interpolate_at_tracers(s.tracer_x, s.tracer_start, s.tracer_index, xg,
                                            mirrored_velocity(s.src, v_now, np.empty_like(vg)), mg, rhog, pg, hg,
                                            cfg.kernel_id)
        # The wall's force: its images' push, plus the last step's stops (as the FEM's).
        writer.add_history(_history_row(t, s.x, s.tracer_x, at_tracers, probe_table, s.kinetic,
                                        s.internal, s.contact_energy,
                                        float((s.m * wall_az).sum()) + s.wall_stop_force, s.body))
    if snap_now:
        # Snapshots list particles in layout order, whatever the storage order.
        k = s.position_of
        writer.add_snapshot(t, s.x[k], {"pressure": p[k], "density": s.rho[k], "velocity": v_now[k],
                                        "h": s.h[k], "mass": s.m[k], "internal_energy": s.e[k],
                                        "av_alpha": alpha_used[k], "particle_id": s.particle_id[k]})
        times.snapshot_taken()
    bad = diagnose(s.x, v_now, s.rho, s.e, s.h, cfg.h0, t, s.particle_id)
    if bad:
        raise BlowUp(bad)
    check_energy_drift(s.kinetic + s.internal + s.contact_energy, s.energy0, cfg.max_energy_error,
                       "sph.max_energy_error", t,
                       lambda: largest_energy_particle(s.x, v_now, s.rho, s.e, s.h, s.particle_id))
    if last:
        return True

    dt = cfl_time_step(s.h, c, mu_max, s.acc, cfg.courant, alpha_used, beta_used)
    if s.step == 0:
        s.dt_first = dt
    check_time_step(dt, s.dt_first, t, times.t_end, s.step, cfg.min_dt_ratio, cfg.max_steps, "sph",
                    lambda: _step_setter(s.h, c, mu_max, s.acc, alpha_used, beta_used, s.x, s.particle_id))
    dt, t_next = times.step(t, dt)
    if times.shaped_by_end and shaped_by_end is not None:
        shaped_by_end()
    s.v_half += 0.5 * (s.dt_prev + dt) * s.acc
    removed, impulse = stop_at_wall(s.x, s.v_half, s.m, dt)
    s.contact_energy += removed
    s.wall_stop_force = impulse / (0.5 * (s.dt_prev + dt))
    vg = mirrored_velocity(s.src, s.v_half, vg)
    # The tracers move with v^{n+1/2} interpolated at x^n, as the particles drift.
    tracer_v = interpolate_at_tracers(s.tracer_x, s.tracer_start, s.tracer_index, xg, vg, mg, rhog, pg, hg,
                                      cfg.kernel_id)
    rho_dot, rho_dot_wall, heating, curl = continuity_and_heating_rates(
        xg, vg, mg, rhog, cg, hg, n, s.start, s.index, cfg.kernel_id, alpha_g, beta_g, cfg.eta2, cfg.viscosity,
        s.n_chunks, cfg.limiter)
    # The wall only pushes (design §4): a particle in tension is not held by it, so its images
    # change neither its density nor (energy_update) its energy.
    if not cfg.wall_pulls:
        rho_dot = unilateral_wall_rate(rho_dot, rho_dot_wall, p)
    if cfg.limiter:
        s.balsara = balsara_factor(s.rho, rho_dot, curl, c, s.h)
    if cfg.switch:
        s.alpha += dt * viscosity_switch_rate(s.alpha, cfg.alpha_min, cfg.alpha_max, cfg.av_decay, s.h, c, s.rho,
                                              rho_dot)
        np.clip(s.alpha, cfg.alpha_min, cfg.alpha_max, out=s.alpha)
    if cfg.variable_h:
        s.h += dt * smoothing_length_rate(s.h, s.rho, rho_dot)
    drift(s.x, s.v_half, dt)
    advance_tracers(s.tracer_x, tracer_v, dt)
    rho_new = s.rho + dt * rho_dot
    s.e = energy_update(s.e, s.rho, rho_new, p, rho_dot, heating, dt, cfg.eos)
    if not cfg.use_summation:
        s.rho = rho_new
    s.t = t_next
    s.step += 1
    s.dt_prev = dt
    s.dt_min, s.dt_max = min(s.dt_min, dt), max(s.dt_max, dt)
    return False


def run(case: Case, out_dir, quiet: bool = False, resume: bool = False, checkpoint_every: int = 0,
        overwrite: bool = False) -> dict:
    """Run the SPH method on `case` and write the run record to `out_dir` (impact/driver.py).
    Returns the summary.

    `resume` continues the interrupted record in `out_dir` from its checkpoint; `overwrite`
    replaces a record there (without it, a record there is an error);
    `checkpoint_every` > 0 publishes a resumable record every that many steps.
    """
    return drive(case, out_dir, "sph", lambda: SPHRun(case), quiet=quiet, resume=resume,
                 checkpoint_every=checkpoint_every, overwrite=overwrite)


class SPHRun:
    """The SPH's part of a run (impact/driver.py: SolverRun): its layout, settings, work
    arrays and probes, and the State it steps."""

    def __init__(self, case: Case):
        self.case = case
        self.layout = build_layout(case)
        self.h0 = case["sph.h_factor"] * self.layout.spacing
        self.cfg = Settings.of(case, self.h0)
        n = self.layout.n
        self.p, self.c = np.empty(n), np.empty(n)
        self.probe_table = ProbeTable(case.probes)
        self.n_tracers = int(self.probe_table.first[-1])
        self.s: State | None = None

    t = property(lambda self: self.s.t)
    step_count = property(lambda self: self.s.step)
    dt_prev = property(lambda self: self.s.dt_prev)

    def check_checkpoint(self, st, where):
        check_checkpoint(self.layout.n, self.n_tracers, st, where)

    def start(self):
        self.s = State.initial(self.case, self.layout, self.h0)

    def resume(self, st):
        self.s = State.from_checkpoint(st)

    def whole(self) -> bool:
        # No checkpoint before the first neighbour list.
        return self.s.x_build is not None

    def checkpoint(self, times):
        return self.s.checkpoint(times)

    def step(self, times, writer, loop, shaped_by_end) -> bool:
        return step(self.s, self.cfg, self.p, self.c, times, writer, self.probe_table, shaped_by_end)

    def energy(self):
        s = self.s
        return s.kinetic + s.internal + s.contact_energy, s.energy0

    def probes_summary(self) -> dict:
        return self.probe_table.summary()

    def summary(self, loop_s: float, wall_s: float, step0: int) -> dict:
        s, n = self.s, self.layout.n
        # The half list holds each real pair once and each real–ghost pair once.
        ghost_pairs = int(np.count_nonzero(s.index >= n))
        return {
            "n_particles": n,
            "layout": self.layout.description,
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


class ProbeTable:
    """The case's probes as tracers (sph/tracers.py): their first tracer of each, their
    initial radii, and their history columns."""

    MEASURED_BY = (f"a passive tracer at the case's material point (r0, z0), moved with the Shepard-normalised kernel "
                   f"interpolate of the particles' velocity; p, rho and v interpolated the same way; the ring mean over "
                   f"{RING_TRACERS} tracers at (r0, z0) around the axis (sph/tracers.py)")

    def __init__(self, probes):
        self.names = [pr.name for pr in probes]
        x0, self.first = initial_tracers(probes)
        self.r0 = np.array([pr.r for pr in probes], dtype=float)
        # The initial (r, z) of each probe's first tracer, as measured from its position.
        self.measured = [(float(np.hypot(*x0[k, :2])), float(x0[k, 2])) for k in self.first[:-1]]
        self.columns = [f"{name}.{q}" for name in self.names for q in PROBE_QUANTITIES]
        self.ring_columns = [f"{name}.ring.{q}" for name in self.names for q in PROBE_QUANTITIES]

    def summary(self) -> dict:
        return {name: {"r0": r, "z0": z, "measured_by": self.MEASURED_BY,
                       "ring_tracers": int(self.first[k + 1] - self.first[k])}
                for k, (name, (r, z)) in enumerate(zip(self.names, self.measured))}


def _history_row(t, x, tracer_x, at_tracers, table: ProbeTable, kinetic, internal, contact, wall_force, body):
    # The probes from their tracers in one compiled pass; the shape in another.
    point, ring_mean = probe_values(tracer_x, at_tracers, table.first, table.r0)
    point, ring_mean = point.ravel(), ring_mean.ravel()
    radius, height = body_extent(x)
    row = {"t": t}
    row.update(zip(table.columns, point.tolist()))
    row.update(zip(table.ring_columns, ring_mean.tolist()))
    row["energy.kinetic"] = kinetic
    row["energy.internal"] = internal
    row["energy.contact"] = contact
    row["energy.total"] = kinetic + internal + contact
    row["wall.force"] = wall_force
    row["shape.radius"] = radius
    row["shape.height"] = height
    row["shape.radius_body"], row["shape.height_body"], row["shape.detached_mass"] = body
    return row
