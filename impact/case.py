"""Case files: loading, validation and the resolved case (design §1 "Case files", §10).

Every key a case may hold is declared once, with its physical kind, its default (REQUIRED
when the case must give it) and its meaning: the physical model's here (`MODEL_PARAMETERS`),
each solver's in its own package (impact/solvers.py), merged by `parameters()`. A case file is TOML; values
may carry units as strings ("100 m/s"); bare numbers are internal units (cm, g, µs).
Problems are reported as `CaseError`, whose message names the key, the value and what is
allowed; the command-line tools turn it into exit status 2.
"""
from __future__ import annotations

import dataclasses
import difflib
import functools
import hashlib
import json
import math
import re
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from .eos import eos_parameters
from .parameters import MAX_INTEGER, REQUIRED, CaseError, Parameter, nonnegative, positive
from .solvers import SOLVERS, solver_parameters
from .units import UnitError, to_internal

P = Parameter
# The physical model, shared by every solver; each solver declares its own section's keys in
# its package (sph/parameters.py, reference_fem/parameters.py), merged by `parameters()`.
MODEL_PARAMETERS: dict[str, Parameter] = {
    "name": P("str", REQUIRED, "case name, used in record summaries and report paths"),
    "geometry.shape": P("choice", REQUIRED, "body shape", choices=("cylinder",)),
    "geometry.radius": P("length", REQUIRED, "cylinder radius R", positive, "a length > 0"),
    "geometry.height": P("length", REQUIRED, "cylinder height H", positive, "a length > 0"),
    "impact.velocity": P("velocity", REQUIRED, "speed towards the wall", positive, "a speed > 0"),
    "impact.wall": P("choice", "unilateral",
                     "the rigid frictionless wall: unilateral (pushes only; liquid may lift off) or "
                     "bilateral (also holds liquid in tension); nothing crosses it either way",
                     choices=("unilateral", "bilateral")),
    "material.density": P("density", REQUIRED, "initial density ρ0", positive, "a density > 0"),
    "material.viscosity": P("viscosity", 0.0, "dynamic viscosity", nonnegative, "a viscosity >= 0"),
    "material.pressure_cutoff": P("pressure", -math.inf,
                                  "most tensile pressure the liquid holds (default: none, eq. 15)",
                                  lambda x: x <= 0, "a pressure <= 0"),
    "material.eos.model": P("choice", REQUIRED, "equation of state", choices=("gruneisen",)),
    "material.eos.C": P("velocity", REQUIRED, "Us–up intercept C", positive, "a speed > 0"),
    "material.eos.S1": P("dimensionless", REQUIRED, "Us–up slope S1", nonnegative, "a number >= 0"),
    "material.eos.S2": P("dimensionless", REQUIRED, "Us–up coefficient S2"),
    "material.eos.S3": P("dimensionless", REQUIRED, "Us–up coefficient S3"),
    "material.eos.gamma0": P("dimensionless", REQUIRED, "Grüneisen gamma γ0", nonnegative, "a number >= 0"),
    "material.eos.a": P("dimensionless", REQUIRED, "first-order volume correction a"),
    "material.eos.E0": P("pressure", REQUIRED, "initial internal energy per initial volume",
                         nonnegative, "an energy per volume >= 0"),
    # Not the model: which member of an ensemble of the case a run is (impact/ensemble.py),
    # applied the same way by every solver.
    "ensemble.member": P("int", 0, "ensemble member k: 0 is the case itself; k >= 1 moves the initial points "
                         "(particles, mesh nodes) by a uniform draw in ±ensemble.perturbation spacings, seeded by k",
                         nonnegative, "an integer >= 0"),
    "ensemble.perturbation": P("dimensionless", 1e-9, "the members' perturbation, in spacings of the method",
                               lambda x: 0 < x <= 1e-3, "a number in (0, 1e-3]"),
}
SECTIONS = {"geometry", "impact", "material", "material.eos", "ensemble", *SOLVERS}
# Member 0 is the case whatever the perturbation size: its ensemble keys leave its hash alone.
ENSEMBLE_KEYS = ("ensemble.member", "ensemble.perturbation")


@functools.lru_cache(maxsize=1)
def parameters() -> dict[str, Parameter]:
    """The one table a case is validated against: the model's keys, then each solver's. Built
    on first use (the solvers' tables import impact.parameters, never this module) and once:
    it is looked up for every key of every case."""
    return {**MODEL_PARAMETERS, **solver_parameters()}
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
        own = tuple(f"{name}." for name in SOLVERS)
        return {k: v for k, v in self.values.items() if not k.startswith(own) or k.startswith(solver + ".")}

    def hash(self, solver: str) -> str:
        """Hash of the resolved case and the solver's settings (design §3 `case_hash`), without
        the end time and the snapshot times (the record keeps them as its own fields): they
        say how far a run goes and what it saves, not what it solves, so a record extended to
        a later end (`--resume --t-end LATER`) is still a record of its case. The ensemble keys
        enter only for a member (ensemble.member ≥ 1): member 0 is the case itself."""
        payload = {"solver": solver, "values": _jsonable(hashed_values(self.values, solver)),
                   "probes": [dataclasses.asdict(p) for p in self.probes]}
        text = json.dumps(payload, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def to_dict(self) -> dict:
        """The resolved case as a record keeps it (summary `resolved_case`): the values in the
        internal units, each value's unit beside it (`units`, "" for a plain number), the probes."""
        from .units import INTERNAL_UNITS

        table = parameters()
        units = {k: ("us" if table[k].kind == "times" else INTERNAL_UNITS.get(table[k].kind, ""))
                 for k in self.values if k in table}
        return {"values": _jsonable(self.values), "units": units,
                "probes": [dataclasses.asdict(p) for p in self.probes]}


def hashed_values(values: dict, solver: str) -> dict:
    """The resolved values that enter `solver`'s case hash (Case.hash): the problem and the
    solver's own section, without its end and snapshot times, and without the ensemble keys
    for member 0 (the case itself). Works on a record's `resolved_case.values` too."""
    own = tuple(f"{name}." for name in SOLVERS)
    dropped = (f"{solver}.t_end", f"{solver}.snapshots") + (ENSEMBLE_KEYS if values.get("ensemble.member") == 0 else ())
    return {k: v for k, v in values.items()
            if (not k.startswith(own) or k.startswith(solver + ".")) and k not in dropped}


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
    table = parameters()
    known = list(table) + sorted(SECTIONS) + ["probes"]
    close = difflib.get_close_matches(key, known, n=1, cutoff=0.6)
    hint = f"; did you mean {close[0]!r}?" if close else f"; allowed keys: {', '.join(table)}"
    return f"{where}: unknown key {key!r} (value {value!r}){hint}"


def _resolve(key: str, raw, where: str):
    par = parameters()[key]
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
    "fem", when given), from parameters(): what `jetbench keys` prints."""
    from .units import INTERNAL_UNITS

    rows = []
    for key, par in parameters().items():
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


def bundled_file(text, bundled: dict) -> Path | None:
    """The file of `bundled` ({name: path}) that `text` names: a bare name, with or without
    .toml; None for anything else (a path, or an unknown name)."""
    text = str(text)
    name = text[:-5] if text.endswith(".toml") else text
    return bundled.get(name) if "/" not in name else None


def resolve_file(text, bundled: dict) -> str:
    """A case or study argument: a path that exists is itself; otherwise a bundled file's
    name. Anything else is returned as given, and loading it names the missing file."""
    text = str(text)
    if Path(text).exists():
        return text
    found = bundled_file(text, bundled)
    return str(found) if found is not None else text


def resolve_case(text) -> str:
    """A case argument: a case file, or a bundled case's name (with or without .toml)."""
    return resolve_file(text, bundled_cases())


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
    table = parameters()
    for key, value in (overrides or {}).items():
        if key not in table:
            raise CaseError(_unknown(key, value, "--set"))
        flat[key] = value
    for key in flat:
        if key not in table:
            raise CaseError(_unknown(key, flat[key], where))
    values = {}
    for key, par in table.items():
        if key in flat:
            values[key] = _resolve(key, flat[key], where)
        elif par.default is REQUIRED:
            raise CaseError(f"{where}: missing key {key!r} ({par.meaning}); allowed: "
                            f"{par.allowed or ('one of ' + ', '.join(map(repr, par.choices)) if par.choices else 'a ' + par.kind)}")
        else:
            values[key] = par.default
    for solver in SOLVERS:
        # A shortened run (--t-end) keeps the snapshots that fall inside it.
        if f"{solver}.t_end" in (overrides or {}) and f"{solver}.snapshots" not in (overrides or {}):
            t_end = values[f"{solver}.t_end"]
            values[f"{solver}.snapshots"] = tuple(t for t in values[f"{solver}.snapshots"] if t <= t_end)
    probes = _resolve_probes(probes_raw, values, where)
    _check_consistency(values, where)
    _check_derived(values, where)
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


# Every derived scale of the model (below), in the internal units (cm, µs, g, Mbar), must lie in
# [DERIVED_RANGE]: the square roots of the smallest normal and the largest double, so that a
# product of any two is still a finite, normal number. A case outside it (a density of 1e-300
# g/cm^3, a speed of 1e308 m/s) is not a physical model the solvers can compute.
DERIVED_RANGE = (math.sqrt(2.2250738585072014e-308), math.sqrt(1.7976931348623157e308))


def derived_scales(values) -> dict:
    """{name: (value in internal units, the keys it is made of)}: the model's mass, speeds,
    plateau pressure, kinetic energy and the time a signal takes to cross the radius, which every
    solver computes from the case before its first step."""
    rho, u, C, S1 = (values["material.density"], values["impact.velocity"], values["material.eos.C"],
                     values["material.eos.S1"])
    R, H = values["geometry.radius"], values["geometry.height"]
    mass = rho * math.pi * R * R * H
    us = C + S1 * u
    return {"mass ρ0·πR²H": (mass, ("material.density", "geometry.radius", "geometry.height")),
            "shock speed C + S1·u": (us, ("material.eos.C", "material.eos.S1", "impact.velocity")),
            "plateau pressure ρ0·Us·u": (rho * us * u, ("material.density", "material.eos.C", "impact.velocity")),
            "kinetic energy ½·m·u²": (0.5 * mass * u * u, ("material.density", "impact.velocity")),
            "crossing time R/(C + u)": (R / (C + u), ("geometry.radius", "material.eos.C", "impact.velocity"))}


def _check_derived(values, where):
    lo, hi = DERIVED_RANGE
    for name, (value, keys) in derived_scales(values).items():
        if not (math.isfinite(value) and lo <= abs(value) <= hi and value > 0):
            shown = ", ".join(f"{k} = {values[k]!r}" for k in keys)
            raise CaseError(f"{where}: the {name} is {value!r} in the internal units (cm, µs, g, Mbar) from {shown}; "
                            f"allowed: values whose derived scales are finite and within [{lo:.3g}, {hi:.3g}]")


def _check_consistency(values, where):
    for solver in SOLVERS:
        t_end = values[f"{solver}.t_end"]
        for t in values[f"{solver}.snapshots"]:
            if not (0 <= t <= t_end):
                raise CaseError(f"{where}: key '{solver}.snapshots' has value {t!r} us; "
                                f"allowed: times in [0, {solver}.t_end = {t_end}] us")
