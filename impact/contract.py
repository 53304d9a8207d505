"""The run-record contract (design §3 "Run records"): what every record holds, declared once.

The solvers' writers (impact/records.py, called by sph/ and reference_fem/) write these
keys and columns, and comparisons/ reads nothing else. impact/record_check.py tells whether a
directory keeps the contract (`python -m impact.record_check DIR ...`; `make check` runs it on
every record of the report).
"""
from __future__ import annotations

import enum
import re


class Status(str, enum.Enum):
    """How a run ended; a summary's `status` is one of these values."""
    COMPLETE = "complete"                   # reached its end time
    ELEMENT_INVERTED = "element_inverted"   # the Lagrangian FEM's normal end: its first inverted element
    FAILED = "failed"                       # a blow-up, stopped with a diagnosis in `message`
    INTERRUPTED = "interrupted"             # a signal; the record has a checkpoint to resume from

    @property
    def finished(self) -> bool:
        """A run a comparison may read: it reached its end, or the FEM's first inverted element."""
        return self in (Status.COMPLETE, Status.ELEMENT_INVERTED)

    @property
    def ended(self) -> bool:
        """A run that will not go on by itself (a study reuses it; an interrupted one it resumes)."""
        return self is not Status.INTERRUPTED


STATUSES = tuple(s.value for s in Status)
FINISHED_STATUSES = tuple(s.value for s in Status if s.finished)
ENDED_STATUSES = tuple(s.value for s in Status if s.ended)

# The marker of a record this program wrote: only such a directory is ever replaced.
RECORD_FORMAT = "jetbench-run-record/1"
# The solver state a record keeps to go on from (resume, extend).
CHECKPOINT = "checkpoint.npz"


class RecordError(ValueError):
    """A directory that is not a readable run record."""

# summary.json: the keys every record has, with what they mean.
SUMMARY_FIELDS = {
    "format": f"the marker {RECORD_FORMAT!r}",
    "method": "sph | fem",
    "case": "the case's name",
    "case_hash": "hash of the resolved case without its end and snapshot times (resume and extend check it)",
    "status": " | ".join(STATUSES),
    "message": "how it ended, in words (a failure's diagnosis)",
    "t_reached": "the time reached, µs",
    "steps": "time steps taken",
    "wall_s": "wall seconds, over every resumed part",
    "code_version": "the package version, +g<commit> inside its own checkout",
    "units": "the record's units (impact.units.RECORD_UNITS)",
}
SUMMARY_KEYS = tuple(SUMMARY_FIELDS)


# What a JSON value of a record or a study's task list may be (SUMMARY_TYPES here,
# studies/execute.py: TASK_FIELDS): a finite number, one >= 0, a whole count, or None besides.
def is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and v == v and abs(v) != float("inf")


def is_nonnegative(v) -> bool:
    return is_number(v) and v >= 0


def is_count(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def optional(check):
    return lambda v: v is None or check(v)


# What each summary entry a reader relies on must be, where present (impact/reading.py:
# read_summary): every reader gets these types or a RecordError naming the key, never a
# TypeError of its own. A non-finite float is written as its string (records.py _clean_json).
SUMMARY_TYPES = {
    "format": lambda v: isinstance(v, str), "method": lambda v: isinstance(v, str),
    "case": lambda v: isinstance(v, str), "case_hash": lambda v: isinstance(v, str),
    "status": lambda v: isinstance(v, str), "message": lambda v: isinstance(v, str),
    "t_reached": is_nonnegative, "steps": is_count, "wall_s": is_nonnegative,
    "code_version": lambda v: isinstance(v, str), "units": lambda v: isinstance(v, dict),
    "versions": lambda v: isinstance(v, dict),
    "snapshot_times": lambda v: isinstance(v, list) and all(is_number(t) for t in v),
    "probes": lambda v: isinstance(v, dict) and all(isinstance(p, dict) for p in v.values()),
    # The bottom layer (LAYER_QUANTITIES): names and initial radii, one each per line.
    "layer": lambda v: isinstance(v, dict) and isinstance(v.get("names"), list)
    and all(isinstance(n, str) for n in v["names"]) and isinstance(v.get("r0"), list)
    and len(v["r0"]) == len(v["names"]) and all(is_number(r) for r in v["r0"]) and is_number(v.get("z0")),
    "resolved_case": lambda v: isinstance(v, dict) and isinstance(v.get("values"), dict)
    and isinstance(v.get("probes", []), list),
    "t_end": is_number, "energy_relative_error": lambda v: is_number(v) or isinstance(v, str),
    "resumed_from_step": optional(is_count), "signal": optional(lambda v: isinstance(v, str)),
    "column_units": lambda v: isinstance(v, dict) and all(isinstance(u, str) for u in v.values()),
    "started_at": lambda v: isinstance(v, str), "ended_at": lambda v: isinstance(v, str),
    "host": lambda v: isinstance(v, str), "command": lambda v: isinstance(v, str),
    "compile_s": is_nonnegative, "threads": lambda v: is_count(v) and v > 0,
}
# Written by every run from now on (the summary's provenance and units, design §3), not asked
# of records written before them.
PROVENANCE_FIELDS = {
    "column_units": "{history column: its unit} (COLUMN_UNITS)",
    "started_at": "when the run's first sitting started, ISO 8601 UTC",
    "ended_at": "when this record was written, ISO 8601 UTC",
    "host": "the machine of the last sitting", "command": "its command line",
    "compile_s": "seconds compiling Numba kernels (impact/compiling.py)", "threads": "Numba threads at the end",
}
# Keys a complete record of either method writes, which comparisons/ and studies/ read.
COMMON_FIELDS = {
    "versions": "Python and the numerical libraries, as installed (impact.records.library_versions)",
    "snapshot_times": "times of the VTU snapshots, µs",
    "probes": "per probe: its initial r0, z0 (cm) and how it is measured",
    "resolved_case": "the resolved case (impact.case.Case.to_dict): the physical model and every option",
    "t_end": "the end time the run was given, µs",
    "energy_relative_error": "(E_total(end) − E_total(0)) / E_total(0)",
    "resumed_from_step": "the step a resumed run went on from (null when it was not resumed)",
    "signal": "the signal that interrupted it (null otherwise)",
}
METHOD_FIELDS = {
    "sph": {"n_particles": "particles", "layout": "paper | rings | lattice", "h0": "initial smoothing length, cm",
            "spacing": "the layout's particle spacing, cm", "particle_steps_per_s": "the time loop's throughput",
            "mean_neighbours": "mean neighbours per particle", "geometry": "3d | axisymmetric (r–z, each particle a ring)"},
    "fem": {"n_elements": "elements", "n_nodes": "nodes", "element_size": "(Δr, Δz) of the initial mesh, cm",
            "mode": "lagrangian | ale", "element_steps_per_s": "the time loop's throughput",
            "mass_total": "the lumped mass, g", "eroded_elements": "ALE: elements eroded", "threads": "Numba threads"},
}

# history.csv: `t`, the probes' `<probe>.<q>` for q in PROBE_QUANTITIES (an SPH record also
# has the ring means `<probe>.ring.<q>` and, of the particle nearest the probe's point at t = 0,
# `<probe>.particle.<q>` for q in PARTICLE_QUANTITIES), and these.
PROBE_QUANTITIES = ("p", "rho", "ur", "vr", "vz")
PARTICLE_QUANTITIES = ("ur", "vr")
# The bottom layer (design §6 "The open question"): the summary's `layer` names, in order of
# initial radius, the material points of the method's own lowest row (the SPH's lowest
# particles, one per ring; the mesh's tracers at its lowest elements' centres), and each has
# the columns `<name>.<q>` for q in LAYER_QUANTITIES. A record without `layer` has none.
LAYER_QUANTITIES = ("ur", "vr")


def layer_name(k: int) -> str:
    return f"layer_{k:03d}"
HISTORY_COLUMNS = ("energy.kinetic", "energy.internal", "energy.contact", "energy.total", "wall.force",
                   "shape.radius", "shape.height", "shape.radius_body", "shape.height_body", "shape.detached_mass",
                   # impact/integrals.py: the mass and radial momentum beyond r = 1.2 R, and the radius
                   # holding 99 % of the mass
                   "outer.mass", "outer.momentum_r", "shape.front_radius",
                   # impact/integrals.py: the late flow's measures (LATE_FLOW_COLUMNS)
                   "mass.r_mean", "mass.z_cm", "outer.mass_1R", "outer.mass_2R", "outer.mass_3R",
                   "sheet.thickness_2R", "sheet.thickness_3R", "sheet.thickness_4R", "sheet.speed_2R")
METHOD_COLUMNS = {"sph": (), "fem": ("energy.hourglass", "energy.remap", "energy.eroded")}
# The unit of every history column (impact/units.py RECORD_UNITS), written into each summary
# as `column_units`: a probe's quantity by its last name part, the rest by name.
PROBE_UNITS = {"p": "Mbar", "rho": "g/cm^3", "ur": "cm", "vr": "cm/us", "vz": "cm/us"}
COLUMN_UNITS = {"t": "us", "wall.force": "Mbar*cm^2 (1e7 N)", "outer.mass": "g", "outer.momentum_r": "g*cm/us",
                **{f"outer.mass_{k}R": "g" for k in (1, 2, 3)}, "sheet.speed_2R": "cm/us",
                "shape.detached_mass": "1 (a fraction of the mass)", **{c: "1e5 J (g*cm^2/us^2)" for c in
                                               ("energy.kinetic", "energy.internal", "energy.contact", "energy.total",
                                                *METHOD_COLUMNS["fem"])},
                **{c: "cm" for c in ("shape.radius", "shape.height", "shape.radius_body", "shape.height_body",
                                     "shape.front_radius", "mass.r_mean", "mass.z_cm", "sheet.thickness_2R",
                                     "sheet.thickness_3R", "sheet.thickness_4R")}}


# The unit of every snapshot field (point and cell data), written into each VTU's FieldData
# beside its TIME (impact/records.py: add_snapshot) and into the summary (`snapshot_units`).
SNAPSHOT_UNITS = {"pressure": "Mbar", "density": "g/cm^3", "velocity": "cm/us", "h": "cm", "mass": "g",
                  "internal_energy": "cm^2/us^2 (1e5 J/g)", "av_alpha": "1", "particle_id": "1", "area": "cm^2",
                  "eroded": "1 (a flag)", "points": "cm"}


def column_units(columns) -> dict:
    """{column: unit} for a history's columns; KeyError for a column without a declared unit,
    so a new column cannot enter a record without one."""
    return {c: COLUMN_UNITS[c] if c in COLUMN_UNITS else PROBE_UNITS[c.rsplit(".", 1)[-1]] for c in columns}
# The only cells that may be NaN (never ±inf): an eroded FEM element's pressure and density
# at a probe, and the body measures once no body is connected to the axis.
UNDEFINED_ALLOWED = re.compile(r"[A-Za-z][A-Za-z0-9_]*(\.ring)?\.(p|rho)|shape\.(radius|height)_body")


def required_columns(summary: dict) -> list[str]:
    """The history columns a comparison may read from the record of `summary`."""
    columns = ["t", *HISTORY_COLUMNS, *METHOD_COLUMNS.get(summary.get("method"), ())]
    rings = summary.get("method") == "sph"
    for name in summary.get("probes", {}) or {}:
        columns += [f"{name}.{q}" for q in PROBE_QUANTITIES]
        if rings:
            columns += [f"{name}.ring.{q}" for q in PROBE_QUANTITIES]
            columns += [f"{name}.particle.{q}" for q in PARTICLE_QUANTITIES]
    for name in (summary.get("layer") or {}).get("names", []):
        columns += [f"{name}.{q}" for q in LAYER_QUANTITIES]
    return columns


def required_summary_keys(summary: dict) -> list[str]:
    """The summary keys a record of `summary`'s method and status must have: every record
    the SUMMARY_KEYS; a finished one also the common and its method's fields."""
    keys = list(SUMMARY_KEYS)
    if summary.get("status") in FINISHED_STATUSES:
        keys += list(COMMON_FIELDS) + list(METHOD_FIELDS.get(summary.get("method"), {}))
    return keys
