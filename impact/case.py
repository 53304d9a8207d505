"""Case files: loading, validation and the resolved case (design §1 "Case files", §10).

Every key a case may hold is declared once, in `PARAMETERS`, with its physical kind, its
default (REQUIRED when the case must give it) and its meaning. A case file is TOML; values
may carry units as strings ("100 m/s"); bare numbers are internal units (cm, g, µs).
Problems are reported as `CaseError`, whose message names the key, the value and what is
allowed; the command-line tools turn it into exit status 2.
"""
from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import math
import re
import tomllib
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .eos import eos_parameters
from .units import UnitError, to_internal

REQUIRED = object()


class CaseError(ValueError):
    """A case that cannot be run; the message says which key, which value, what is allowed."""


@dataclasses.dataclass(frozen=True)
class Parameter:
    kind: str                 # unit kind (impact.units), or "str", "int", "bool", "choice", "times"
    default: Any
    meaning: str
    check: Callable[[Any], bool] | None = None
    allowed: str = ""         # words for the error message when `check` fails
    choices: tuple = ()


def _positive(x):
    return x > 0


def _nonnegative(x):
    return x >= 0


# Below this a Courant number only makes a run crawl: 1e-3 is 300x below the SPH default.
MIN_COURANT = 1e-3
# The time-step collapse rule (impact.interrupt.check_time_step), the same for both solvers.
MIN_DT_RATIO = 1e-4
MIN_DT_MEANING = ("stop as failed when the time step falls below this fraction of the first step's (a "
                  "collapsed step: the run would never end)")
MAX_STEPS = 100_000_000
MAX_STEPS_MEANING = ("stop as failed when the time step is so small that reaching t_end would take more than "
                     "this many steps")
# No count a case may give is larger (a resolution, an interval): a bigger integer is refused
# before any size is computed from it.
MAX_INTEGER = 1_000_000_000

P = Parameter
PARAMETERS: dict[str, Parameter] = {
    "name": P("str", REQUIRED, "case name, used in record summaries and report paths"),
    "geometry.shape": P("choice", REQUIRED, "body shape", choices=("cylinder",)),
    "geometry.radius": P("length", REQUIRED, "cylinder radius R", _positive, "a length > 0"),
    "geometry.height": P("length", REQUIRED, "cylinder height H", _positive, "a length > 0"),
    "impact.velocity": P("velocity", REQUIRED, "speed towards the wall", _positive, "a speed > 0"),
    "impact.wall": P("choice", "unilateral",
                     "the rigid frictionless wall: unilateral (pushes only; liquid may lift off) or "
                     "bilateral (also holds liquid in tension); nothing crosses it either way",
                     choices=("unilateral", "bilateral")),
    "material.density": P("density", REQUIRED, "initial density ρ0", _positive, "a density > 0"),
    "material.viscosity": P("viscosity", 0.0, "dynamic viscosity", _nonnegative, "a viscosity >= 0"),
    "material.pressure_cutoff": P("pressure", -math.inf,
                                  "most tensile pressure the liquid holds (default: none, eq. 15)",
                                  lambda x: x <= 0, "a pressure <= 0"),
    "material.eos.model": P("choice", REQUIRED, "equation of state", choices=("gruneisen",)),
    "material.eos.C": P("velocity", REQUIRED, "Us–up intercept C", _positive, "a speed > 0"),
    "material.eos.S1": P("dimensionless", REQUIRED, "Us–up slope S1", _nonnegative, "a number >= 0"),
    "material.eos.S2": P("dimensionless", REQUIRED, "Us–up coefficient S2"),
    "material.eos.S3": P("dimensionless", REQUIRED, "Us–up coefficient S3"),
    "material.eos.gamma0": P("dimensionless", REQUIRED, "Grüneisen gamma γ0", _nonnegative, "a number >= 0"),
    "material.eos.a": P("dimensionless", REQUIRED, "first-order volume correction a"),
    "material.eos.E0": P("pressure", REQUIRED, "initial internal energy per initial volume",
                         _nonnegative, "an energy per volume >= 0"),
    # --- SPH solver settings (sph/) ---
    "sph.layout": P("choice", "rings", "initial particles: the paper's 16×92 model, rings or a lattice",
                    choices=("paper", "rings", "lattice")),
    "sph.resolution": P("int", 1, "particle spacing divided by this factor", _positive, "an integer >= 1"),
    "sph.spacing": P("length", 0.0, "base particle spacing for rings/lattice (0: R/5.5)",
                     _nonnegative, "a length >= 0"),
    "sph.t_end": P("time", REQUIRED, "end time of the SPH run", _positive, "a time > 0"),
    "sph.snapshots": P("times", (), "times of the particle snapshots"),
    "sph.kernel": P("choice", "quadratic", "smoothing kernel",
                    choices=("quadratic", "cubic_spline", "wendland_c2")),
    "sph.h_factor": P("dimensionless", 1.3, "initial h over particle spacing",
                      lambda x: 0.8 <= x <= 3.0, "a number in [0.8, 3]"),
    "sph.variable_h": P("bool", True, "evolve h by dh/dt = (h/3)∇·v (design §2.3)"),
    "sph.density": P("choice", "continuity", "density by the continuity equation or by summation",
                     choices=("continuity", "summation")),
    "sph.courant": P("dimensionless", 0.3, "Courant number of the CFL time step",
                     lambda x: MIN_COURANT <= x <= 1, f"a number in [{MIN_COURANT:g}, 1]"),
    "sph.av_alpha": P("dimensionless", 1.0, "Monaghan artificial viscosity α (the maximum, with the switch)",
                      _nonnegative, "a number >= 0"),
    "sph.av_beta": P("dimensionless", 2.0, "Monaghan artificial viscosity β (scaled with α/av_alpha)",
                     _nonnegative, "a number >= 0"),
    "sph.av_switch": P("choice", "balsara",
                       "artificial viscosity: Balsara's shear limiter on a constant α (the default, chosen by "
                       "the README's dissipation study), constant α (none), Morris–Monaghan α between "
                       "av_alpha_min and av_alpha, or Morris–Monaghan with the limiter",
                       choices=("balsara", "none", "morris_monaghan", "morris_monaghan_balsara")),
    "sph.av_alpha_min": P("dimensionless", 0.05, "floor of the Morris–Monaghan α", _nonnegative, "a number >= 0"),
    "sph.av_decay": P("dimensionless", 0.2, "Morris–Monaghan decay: α relaxes over h/(av_decay·c)",
                      _positive, "a number > 0"),
    "sph.av_eta2": P("dimensionless", 0.01, "η²/h² regulariser of the viscosity terms", _positive, "a number > 0"),
    "sph.neighbour_skin": P("dimensionless", 0.1, "Verlet skin of the neighbour list, in units of h0 (0: rebuild every step)",
                            _nonnegative, "a number >= 0"),
    "sph.body_every": P("int", 20, "recompute the body connected to the axis (shape.*_body) every this many "
                        "steps; rows between repeat the last value", _positive, "an integer >= 1"),
    "sph.history_every": P("int", 1, "write a history row every this many steps", _positive, "an integer >= 1"),
    "sph.max_energy_error": P("dimensionless", 0.05,
                              "stop as failed when |total energy − initial| exceeds this fraction of the initial",
                              _positive, "a number > 0"),
    "sph.min_dt_ratio": P("dimensionless", MIN_DT_RATIO, MIN_DT_MEANING, lambda x: 0 < x < 1, "a number in (0, 1)"),
    "sph.max_steps": P("int", MAX_STEPS, MAX_STEPS_MEANING, _positive, "an integer >= 1"),
    # --- FEM reference settings (reference_fem/) ---
    "fem.element_size": P("length", 0.01, "element size of the r–z mesh", _positive, "a length > 0"),
    "fem.refine": P("int", 1, "element size divided by this factor", _positive, "an integer >= 1"),
    "fem.t_end": P("time", REQUIRED, "end time of the FEM run (or first inverted element)", _positive, "a time > 0"),
    "fem.snapshots": P("times", (), "times of the mesh snapshots"),
    "fem.courant": P("dimensionless", 0.9, "safety factor of the stable time step",
                     lambda x: MIN_COURANT <= x <= 1, f"a number in [{MIN_COURANT:g}, 1]"),
    "fem.bulk_q1": P("dimensionless", 1.5, "quadratic bulk viscosity coefficient Q1", _nonnegative, "a number >= 0"),
    "fem.bulk_q2": P("dimensionless", 0.06, "linear bulk viscosity coefficient Q2", _nonnegative, "a number >= 0"),
    "fem.hourglass_qh": P("dimensionless", 0.1, "Flanagan–Belytschko viscous hourglass coefficient",
                          _nonnegative, "a number >= 0"),
    "fem.uniaxial_strain": P("bool", False, "hold v_r = 0 everywhere (a verification mode: 1D strain)"),
    "fem.mode": P("choice", "lagrangian",
                  "lagrangian (stops at the first invalid element) or ale (rezone and remap, design §5)",
                  choices=("lagrangian", "ale")),
    "fem.validity": P("choice", "corners",
                      "when an element is invalid: a non-positive corner Jacobian, or a non-positive "
                      "one-point (centroid) volume as in LS-DYNA's default solid",
                      choices=("corners", "centroid")),
    "fem.ale_min_quality": P("dimensionless", 0.9,
                             "ALE: rezone when the smallest scaled corner Jacobian falls below this",
                             lambda x: 0 < x < 1, "a number in (0, 1)"),
    "fem.ale_dt_ratio": P("dimensionless", 0.9,
                          "ALE: also rezone when the stable time step falls below this fraction of its value "
                          "after the last rezone (thinning elements keep their corner angles)",
                          lambda x: 0 < x < 1, "a number in (0, 1)"),
    "fem.ale_check_every": P("int", 20, "ALE: check the mesh quality every this many steps", _positive,
                             "an integer >= 1"),
    "fem.ale_surface": P("dimensionless", 0.5,
                         "ALE: how far free-surface nodes move towards equal arc-length spacing along the "
                         "surface at a rezone (0: they stay)", lambda x: 0 <= x <= 1, "a number in [0, 1]"),
    "fem.ale_surface_height": P("dimensionless", 0.5,
                                "ALE: blend of the outer free surface's node spacing from equal arc length (0) "
                                "towards equal height (1): fewer layers along a sheet on the wall, so thicker "
                                "elements in its neck", lambda x: 0 <= x < 1, "a number in [0, 1)"),
    "fem.ale_remesh": P("bool", False,
                        "ALE: move to a new grid (other element counts, same body) when the rezone cannot "
                        "keep the old one valid or the time step has collapsed (reference_fem/remesh.py)"),
    "fem.ale_remesh_dt_ratio": P("dimensionless", 0.1,
                                 "ALE: remesh when the stable time step falls below this fraction of its value "
                                 "after the last remesh", lambda x: 0 < x < 1, "a number in (0, 1)"),
    "fem.ale_erosion_dt_ratio": P("dimensionless", 0.02,
                                  "ALE: erode an element (no more stress, its internal energy recorded as "
                                  "energy.eroded, its mass kept on its nodes) when its stable time step falls "
                                  "below this fraction of the first step's, or when it folds between rezones; "
                                  "0: never (the run stops at the first folded element). Relative to the "
                                  "first step, so the eroded thickness scales with the element size",
                                  lambda x: 0 <= x < 1, "a number in [0, 1)"),
    "fem.ale_max_eroded_mass": P("dimensionless", 0.75,
                                 "ALE: stop as failed when the eroded mass exceeds this fraction of the total",
                                 lambda x: 0 < x <= 1, "a number in (0, 1]"),
    "fem.ale_sweeps": P("int", 10, "ALE: Winslow smoothing sweeps per rezone", _positive, "an integer >= 1"),
    "fem.history_every": P("int", 1, "write a history row every this many steps", _positive, "an integer >= 1"),
    "fem.max_energy_error": P("dimensionless", 0.05,
                              "stop as failed when |total energy − initial| exceeds this fraction of the initial",
                              _positive, "a number > 0"),
    "fem.min_dt_ratio": P("dimensionless", MIN_DT_RATIO, MIN_DT_MEANING, lambda x: 0 < x < 1, "a number in (0, 1)"),
    "fem.max_steps": P("int", MAX_STEPS, MAX_STEPS_MEANING, _positive, "an integer >= 1"),
}
SECTIONS = {"geometry", "impact", "material", "material.eos", "sph", "fem"}
PROBE_KEYS = {"name": "str", "r": "length", "z": "length"}

@dataclasses.dataclass(frozen=True)
class Probe:
    name: str
    r: float
    z: float


@dataclasses.dataclass(frozen=True)
class Case:
    """A validated case: `values` maps every declared key to its internal-unit value."""
    values: dict
    probes: tuple
    source: str = ""

    def __getitem__(self, key):
        return self.values[key]

    @property
    def radius(self):
        return self.values["geometry.radius"]

    @property
    def height(self):
        return self.values["geometry.height"]

    @property
    def velocity(self):
        return self.values["impact.velocity"]

    @property
    def rho0(self):
        return self.values["material.density"]

    @property
    def name(self):
        return self.values["name"]

    def base_spacing(self) -> float:
        """The rings/lattice particle spacing before the resolution factor: sph.spacing, or
        R/5.5 when it is 0."""
        return self.values["sph.spacing"] or self.radius / 5.5

    def eos(self) -> np.ndarray:
        v = self.values
        return eos_parameters(v["material.density"], v["material.eos.C"], v["material.eos.S1"],
                              v["material.eos.S2"], v["material.eos.S3"], v["material.eos.gamma0"],
                              v["material.eos.a"], v["material.pressure_cutoff"])

    def shock_speed(self) -> float:
        """Us = C + S1·u of the impact (design §7)."""
        return self.values["material.eos.C"] + self.values["material.eos.S1"] * self.velocity

    def water_hammer_pressure(self) -> float:
        """ρ0·Us·u, the bottom-centre pressure until the edge release arrives (design §7)."""
        return self.rho0 * self.shock_speed() * self.velocity

    def section(self, solver: str) -> dict:
        """The resolved values a solver depends on: the problem plus its own settings."""
        return {k: v for k, v in self.values.items()
                if not (k.startswith("sph.") or k.startswith("fem.")) or k.startswith(solver + ".")}

    def hash(self, solver: str) -> str:
        """Hash of the resolved case and the solver's settings (design §3 `case_hash`), without
        the end time and the snapshot times (the record keeps them as its own fields): they
        say how far a run goes and what it saves, not what it solves, so a record extended to
        a later end (`--resume --t-end LATER`) is still a record of its case."""
        values = {k: v for k, v in self.section(solver).items()
                  if k not in (f"{solver}.t_end", f"{solver}.snapshots")}
        payload = {"solver": solver, "values": _jsonable(values),
                   "probes": [dataclasses.asdict(p) for p in self.probes]}
        text = json.dumps(payload, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def to_dict(self) -> dict:
        return {"values": _jsonable(self.values), "probes": [dataclasses.asdict(p) for p in self.probes]}


def _jsonable(values: dict) -> dict:
    out = {}
    for k, v in values.items():
        if isinstance(v, float) and math.isinf(v):
            v = "-inf" if v < 0 else "inf"
        elif isinstance(v, tuple):
            v = list(v)
        out[k] = v
    return out


def _flatten(table: dict, prefix: str, out: dict, where: str):
    for key, value in table.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, dict):
            if dotted not in SECTIONS:
                raise CaseError(_unknown(dotted, value, where))
            _flatten(value, dotted + ".", out, where)
        else:
            out[dotted] = value


def _unknown(key, value, where):
    known = list(PARAMETERS) + sorted(SECTIONS) + ["probes"]
    close = difflib.get_close_matches(key, known, n=1, cutoff=0.6)
    hint = f"; did you mean {close[0]!r}?" if close else f"; allowed keys: {', '.join(PARAMETERS)}"
    return f"{where}: unknown key {key!r} (value {value!r}){hint}"


def _resolve(key: str, raw, where: str):
    par = PARAMETERS[key]
    kind = par.kind
    bad = f"{where}: key {key!r} has value {raw!r}"
    if kind == "str":
        if not isinstance(raw, str) or not raw.strip():
            raise CaseError(f"{bad}; allowed: a non-empty string")
        return raw
    if kind == "choice":
        if raw not in par.choices:
            raise CaseError(f"{bad}; allowed: one of {', '.join(map(repr, par.choices))}")
        return raw
    if kind == "bool":
        if not isinstance(raw, bool):
            raise CaseError(f"{bad}; allowed: true or false")
        return raw
    if kind == "int":
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise CaseError(f"{bad}; allowed: {par.allowed or 'an integer'}")
        if abs(raw) > MAX_INTEGER:
            shown = repr(raw) if raw.bit_length() < 200 else f"an integer of {_digits(raw)} digits"
            raise CaseError(f"{where}: key {key!r} has value {shown}; allowed: {par.allowed or 'an integer'}, "
                            f"at most {MAX_INTEGER:.0e}")
        value = raw
    elif kind == "times":
        if not isinstance(raw, (list, tuple)):
            raise CaseError(f"{bad}; allowed: a list of times, e.g. [\"0 us\", \"9 us\"]")
        try:
            times = tuple(sorted(to_internal(t, "time") for t in raw))
        except UnitError as exc:
            raise CaseError(f"{bad}; {exc}; allowed: times such as \"9 us\"") from None
        except (TypeError, ValueError, OverflowError, ArithmeticError) as exc:
            raise CaseError(f"{bad}; not a list of times ({exc.__class__.__name__}); allowed: times such as "
                            "\"9 us\"") from None
        if not all(math.isfinite(t) for t in times):
            raise CaseError(f"{bad}; allowed: finite times")
        return times
    else:
        try:
            value = to_internal(raw, kind)
        except UnitError as exc:
            raise CaseError(f"{bad}; {exc}; allowed: {par.allowed or 'a ' + kind}") from None
        except (TypeError, ValueError, OverflowError, ArithmeticError) as exc:   # text pint reads oddly
            raise CaseError(f"{bad}; not a quantity ({exc.__class__.__name__}); "
                            f"allowed: {par.allowed or 'a ' + kind}") from None
        if not math.isfinite(value) and not (key == "material.pressure_cutoff" and value == -math.inf):
            raise CaseError(f"{bad}; allowed: a finite number")
    if par.check is not None and not par.check(value):
        raise CaseError(f"{bad}; allowed: {par.allowed}")
    return value


def _digits(value: int) -> str:
    """How many decimal digits `value` has (str() of one beyond 4300 digits is an error)."""
    try:
        return str(len(str(abs(value))))
    except ValueError:
        return f"about {math.floor(math.log10(abs(value))) + 1}"


def parse_override(text: str) -> tuple[str, Any]:
    """`KEY=VALUE` from the command line; VALUE is read as TOML, else taken as a string."""
    if "=" not in text:
        raise CaseError(f"--set {text!r}: expected KEY=VALUE, e.g. sph.courant=0.2")
    key, value = text.split("=", 1)
    key, value = key.strip(), value.strip()
    try:
        parsed = tomllib.loads(f"v = {value}")["v"]
    except (tomllib.TOMLDecodeError, ValueError):    # ValueError: an integer beyond 4300 digits
        parsed = value
    return key, parsed


def parameter_rows(section: str | None = None) -> list[tuple[str, str, str, str]]:
    """(key, default, unit, meaning) of every case key (of one solver's section, "sph" or
    "fem", when given), from PARAMETERS: what `jetbench keys` prints."""
    from .units import INTERNAL_UNITS

    rows = []
    for key, par in PARAMETERS.items():
        if section is not None and not key.startswith(section + "."):
            continue
        if par.default is REQUIRED:
            default = "required"
        elif isinstance(par.default, bool):
            default = str(par.default).lower()
        elif isinstance(par.default, tuple):
            default = "[" + ", ".join(f"{v:g}" for v in par.default) + "]"
        elif isinstance(par.default, float):
            default = f"{par.default:g}"
        else:
            default = str(par.default)
        if par.kind in INTERNAL_UNITS:
            unit = INTERNAL_UNITS[par.kind] or "1"
        elif par.kind == "times":
            unit = INTERNAL_UNITS["time"]
        else:
            unit = par.kind
        meaning = par.meaning + (f" (one of: {', '.join(par.choices)})" if par.kind == "choice" else "")
        rows.append((key, default, unit, meaning))
    return rows


def bundled_cases() -> dict:
    """{name: path} of the case files shipped with the package: jetbench/cases/ in an
    installed wheel, the checkout's cases/ in a checkout or an editable install."""
    root = Path(__file__).resolve().parent.parent
    for folder in (root / "jetbench" / "cases", root / "cases"):
        if folder.is_dir():
            return {p.stem: p for p in sorted(folder.glob("*.toml"))}
    return {}


def resolve_case(text) -> str:
    """A case argument: a path that exists is itself; otherwise a bundled case's name (with
    or without .toml). Anything else is returned as given, and loading it names the missing file."""
    text = str(text)
    if Path(text).exists():
        return text
    name = text[:-5] if text.endswith(".toml") else text
    cases = bundled_cases()
    return str(cases[name]) if name in cases and "/" not in name else text


def load_case(path, overrides: dict | None = None) -> Case:
    """Read, complete with defaults and validate a case file."""
    path = Path(path)
    name = repr(str(path))
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        names = ", ".join(bundled_cases()) or "none"
        raise CaseError(f"case file {name} does not exist; allowed: a case file, or a bundled case's name "
                        f"({names})") from None
    except IsADirectoryError:
        raise CaseError(f"case file {name} is a directory; allowed: a TOML file such as cases/paper.toml") from None
    except OSError as exc:   # permissions, a device, a broken link…
        raise CaseError(f"case file {name} cannot be read ({exc.strerror or exc.__class__.__name__})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise CaseError(f"case file {name} is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}); "
                        "allowed: a TOML file") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"{path}: not valid TOML ({exc})") from None
    if not raw:   # nothing, or only blanks and comments
        raise CaseError(f"case file {name} is empty; allowed: a TOML case such as cases/paper.toml")
    return case_from_dict(raw, overrides, where=str(path))


def case_from_dict(raw: dict, overrides: dict | None = None, where: str = "case") -> Case:
    raw = dict(raw)
    probes_raw = raw.pop("probes", [])
    flat: dict = {}
    _flatten(raw, "", flat, where)
    for key, value in (overrides or {}).items():
        if key not in PARAMETERS:
            raise CaseError(_unknown(key, value, "--set"))
        flat[key] = value
    for key in flat:
        if key not in PARAMETERS:
            raise CaseError(_unknown(key, flat[key], where))
    values = {}
    for key, par in PARAMETERS.items():
        if key in flat:
            values[key] = _resolve(key, flat[key], where)
        elif par.default is REQUIRED:
            raise CaseError(f"{where}: missing key {key!r} ({par.meaning}); allowed: "
                            f"{par.allowed or ('one of ' + ', '.join(map(repr, par.choices)) if par.choices else 'a ' + par.kind)}")
        else:
            values[key] = par.default
    for solver in ("sph", "fem"):
        # A shortened run (--t-end) keeps the snapshots that fall inside it.
        if f"{solver}.t_end" in (overrides or {}) and f"{solver}.snapshots" not in (overrides or {}):
            t_end = values[f"{solver}.t_end"]
            values[f"{solver}.snapshots"] = tuple(t for t in values[f"{solver}.snapshots"] if t <= t_end)
    probes = _resolve_probes(probes_raw, values, where)
    _check_consistency(values, where)
    return Case(values=values, probes=probes, source=where)


def _resolve_probes(probes_raw, values, where) -> tuple:
    if not isinstance(probes_raw, list):
        raise CaseError(f"{where}: key 'probes' has value {probes_raw!r}; allowed: an array of tables [[probes]]")
    R, H = values["geometry.radius"], values["geometry.height"]
    probes, seen = [], set()
    for i, entry in enumerate(probes_raw):
        tag = f"{where}: probes[{i}]"
        if not isinstance(entry, dict):
            raise CaseError(f"{tag} has value {entry!r}; allowed: a table with name, r, z")
        for key in entry:
            if key not in PROBE_KEYS:
                close = difflib.get_close_matches(key, list(PROBE_KEYS), n=1)
                hint = f"; did you mean {close[0]!r}?" if close else ""
                raise CaseError(f"{tag}: unknown key {key!r} (value {entry[key]!r}); allowed: name, r, z{hint}")
        for key in PROBE_KEYS:
            if key not in entry:
                raise CaseError(f"{tag}: missing key {key!r}; allowed: name (string), r and z (lengths)")
        name = entry["name"]
        if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", name):
            raise CaseError(f"{tag}: key 'name' has value {name!r}; allowed: letters, digits and _ , starting with a letter")
        if name in seen:
            raise CaseError(f"{tag}: key 'name' has value {name!r}, already used; allowed: a unique name")
        seen.add(name)
        try:
            r = to_internal(entry["r"], "length")
            z = to_internal(entry["z"], "length")
        except UnitError as exc:
            raise CaseError(f"{tag} ({name}): {exc}; allowed: lengths such as \"0.1 cm\"") from None
        if not (0 <= r <= R) or not (0 <= z <= H):
            raise CaseError(f"{tag} ({name}): point (r={r!r}, z={z!r}) cm is outside the body; "
                            f"allowed: 0 <= r <= {R} and 0 <= z <= {H} cm")
        probes.append(Probe(name, r, z))
    return tuple(probes)


def _check_consistency(values, where):
    for solver in ("sph", "fem"):
        t_end = values[f"{solver}.t_end"]
        for t in values[f"{solver}.snapshots"]:
            if not (0 <= t <= t_end):
                raise CaseError(f"{where}: key '{solver}.snapshots' has value {t!r} us; "
                                f"allowed: times in [0, {solver}.t_end = {t_end}] us")


# Planning figures for the memory check, with a margin over what `make bench` measures
# (about 0.9 kB per SPH particle, 0.6 kB per FEM element, beyond the interpreter's own).
SPH_BYTES_PER_PARTICLE = 1500
FEM_BYTES_PER_ELEMENT = 1000
PAPER_PARTICLES = 1472   # sph/layout.py PAPER_MODEL: 16 layers x 92 (tests/test_layout.py ties the two)


def estimated_size(case: Case, solver: str) -> int:
    """Particles (sph) or elements (fem) the case will make, estimated before allocating."""
    R, H = case.radius, case.height
    if solver == "sph":
        k = case["sph.resolution"]
        if case["sph.layout"] == "paper":
            return PAPER_PARTICLES * k ** 3
        spacing = case.base_spacing() / k
        return int(math.pi * R * R * H / spacing ** 3) + 1
    size = case["fem.element_size"] / case["fem.refine"]
    return math.ceil(R / size) * math.ceil(H / size)


def available_memory() -> int:
    """Bytes this process may still use: MemAvailable, capped by a cgroup limit if one is set."""
    avail = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                avail = int(line.split()[1]) * 1024
    except OSError:
        pass
    if avail is None:
        try:
            import os
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            return 1 << 62
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if limit.isdigit():
            avail = min(avail, int(limit))
    except OSError:
        pass
    return avail


def check_memory(case: Case, solver: str, available: int | None = None):
    """CaseError naming the resolution key when the run would not fit in memory (design §10)."""
    available = available_memory() if available is None else available
    size = estimated_size(case, solver)
    if solver == "sph":
        key, what, per = "sph.resolution", "particles", SPH_BYTES_PER_PARTICLE
    else:
        key, what, per = "fem.refine", "elements", FEM_BYTES_PER_ELEMENT
    need = size * per
    if need <= available:
        return
    # Size grows as factor³ (SPH) or factor² (FEM): the limit that would fit.
    power = 3 if solver == "sph" else 2
    shrink = (available / need) ** (1.0 / power)
    if solver == "fem" and case["fem.refine"] == 1:
        key, value = "fem.element_size", case["fem.element_size"]
        allowed = f"fem.element_size >= {value / shrink:.3g} cm here"
    else:
        value = case[key]
        allowed = f"{key} <= {max(int(value * shrink), 0)} here"
    raise CaseError(f"{case.source}: key {key!r} has value {value}: about {size:.3g} {what}, which need about "
                    f"{need / 1e9:.3g} GB, more than the {available / 1e9:.3g} GB available on this machine; "
                    f"allowed: {allowed}")
