"""The study file (TOML) and its expansion into runs.

    base = "paper"                   # a case file relative to the study file, or a bundled case
    solvers = ["sph", "fem"]
    t_end = "1 us"                   # optional: both solvers' end time
    metrics = ["p8.ur", "p8.vr"]     # optional: history columns read at metric_time
    metric_time = "1 us"             # optional: default t_end (or the run's end)
    [factors]                        # any dotted case key, with its levels
    "sph.resolution" = [1, 2]
    "fem.element_size" = ["0.02 cm", "0.01 cm"]
    "material.pressure_cutoff" = ["0 Mbar", "-1 Mbar"]
    [one_at_a_time]                  # optional: named rows, each a change from the base case
    tension = { "material.pressure_cutoff" = -inf }
    kernel_cubic = { "sph.kernel" = "cubic_spline" }
    [ensemble]                       # optional: every run above as members 1..N (impact/ensemble.py)
    members = 10
    perturbation = 1e-9              # optional: the case's ensemble.perturbation (spacings)
    [controls]                       # optional: the negative controls, declared before their runs
    tension = { kind = "model", must_fail = ["validation.p8.ur"] }
    c0_90 = { kind = "model", must_fail = [], sweep = { key = "material.eos.C", factor = 0.9 } }

Each solver gets the full factorial of the factors that apply to it: `sph.*` keys to the
SPH, `fem.*` keys to the FEM, all others (the physical model) to both. A one-at-a-time row
changes only its own keys from the base case (the sensitivity design of design §6) and runs
for each solver every one of its keys applies to: a row of `sph.*` keys for the SPH alone,
a row of model keys for both (so each has a FEM run of its own model). With [ensemble], each
of those runs is instead N members (`ensemble.member` = 1..N), which differ only in the seed of
their initial positions' perturbation; study.csv's `member` column says which (0: no ensemble).
"""
from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import re
import tomllib
from pathlib import Path

from impact.case import CaseError, bundled_cases, bundled_file, load_case, parameters, parse_override, resolve_file
from impact.solvers import SOLVERS as REGISTRY
from impact.units import UnitError, to_internal

SOLVERS = tuple(REGISTRY)
STUDY_KEYS = {"base", "solvers", "t_end", "metrics", "metric_time", "factors", "one_at_a_time", "ensemble", "name",
              "controls"}
CONTROL_KINDS = ("discretisation", "model")
CONTROL_KEYS = {"kind", "must_fail", "sweep"}
ENSEMBLE_TABLE_KEYS = {"members", "perturbation"}     # a study's [ensemble] table
DEFAULT_METRICS = ("p8.ur", "p8.vr")


class StudyError(ValueError):
    """A study that cannot be run: a study file (naming the key, the value and what is
    allowed), or its --out or scheduler (studies/execute.py)."""


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One run of a study: a solver, its factor levels and the case options they make."""
    solver: str
    levels: tuple            # ((key, value), ...) in the study's factor order, this solver's factors
    overrides: tuple         # ((key, value), ...) as `--set` gives them, t_end included
    row: str = ""            # the one-at-a-time row's name; "" for a run of the factorial
    member: int = 0          # the ensemble member (impact/ensemble.py); 0: the case itself

    @property
    def run_id(self) -> str:
        """A readable, filesystem-safe directory name, unique within the study."""
        parts = [f"{k.split('.')[-1]}={v}" for k, v in self.levels]
        text = ("row=" + self.row + ("_" if parts else "") if self.row else "") + ("_".join(parts) or "base")
        safe = re.sub(r"[^A-Za-z0-9=.+-]+", "-", text.replace(" ", ""))[:80]
        digest = hashlib.sha1(json.dumps([self.row, self.levels] if self.row else self.levels,
                                         default=str).encode()).hexdigest()[:8]
        # A member's directory is its run's with the member's number (member 0 keeps the old name).
        return f"{safe}-{digest}" + (f"-member={self.member}" if self.member else "")

    def set_args(self):
        """The solver command's `--set KEY=VALUE` arguments."""
        out = []
        for key, value in self.overrides:
            out += ["--set", f"{key}={toml_literal(value)}"]
        return out


@dataclasses.dataclass(frozen=True)
class Study:
    path: Path
    name: str
    base: Path
    base_text: str           # the base case file's text: workers need no shared file system
    solvers: tuple
    t_end: str | None
    metrics: tuple
    metric_time: float | None
    factors: tuple           # ((key, (levels...)), ...)
    one_at_a_time: tuple = ()    # ((row name, ((key, value), ...)), ...)
    members: int = 0             # [ensemble] members; 0: no ensemble
    perturbation: float | None = None    # [ensemble] perturbation; None: the case's
    controls: tuple = ()         # ((control name, {kind, must_fail, sweep}), ...): [controls]

    def runs(self) -> list[RunSpec]:
        """The full factorial per solver of the factors that apply to it, then the
        one-at-a-time rows (module docstring)."""
        out = []
        for solver in self.solvers:
            end = ((f"{solver}.t_end", self.t_end),) if self.t_end is not None else ()
            mine = [(k, levels) for k, levels in self.factors if applies(k, solver)]
            for combo in itertools.product(*[levels for _, levels in mine]):
                levels = tuple((k, v) for (k, _), v in zip(mine, combo))
                out.append(RunSpec(solver, levels, levels + end))
            for name, changes in self.one_at_a_time:
                if all(applies(k, solver) for k, _ in changes):
                    out.append(RunSpec(solver, changes, changes + end, row=name))
        if not self.members:
            return out
        size = (("ensemble.perturbation", self.perturbation),) if self.perturbation is not None else ()
        return [dataclasses.replace(spec, member=k, overrides=spec.overrides + (("ensemble.member", k),) + size)
                for spec in out for k in range(1, self.members + 1)]

    def case_of(self, spec: RunSpec):
        """The resolved case a run solves, exactly as its solver's command builds it."""
        overrides = dict(parse_override(f"{k}={toml_literal(v)}") for k, v in spec.overrides)
        return load_case(self.base, overrides)


def applies(key: str, solver: str) -> bool:
    section = key.split(".", 1)[0]
    return section == solver or section not in SOLVERS


def toml_literal(value) -> str:
    """A TOML value's text, so `parse_override` gives the value back."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value) if value == value and value not in (float("inf"), float("-inf")) else (
            "nan" if value != value else ("inf" if value > 0 else "-inf"))
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_literal(v) for v in value) + "]"
    raise StudyError(f"value {value!r} cannot be passed to a solver; allowed: a number, string, boolean or list")


def base_case(study_path: Path, text: str) -> Path:
    """A study's `base`: a case file relative to the study file when one is there, otherwise
    a bundled case's name ("paper"), so a study works from any directory and from the wheel."""
    relative = (study_path.parent / text).resolve()
    if relative.is_file():
        return relative
    cases = bundled_cases()
    found = bundled_file(text, cases)
    if found is not None:
        return Path(found).resolve()
    raise StudyError(f"{study_path}: key 'base' has value {text!r}, which is neither a case file (relative to the "
                     f"study file: {relative} does not exist) nor a bundled case; allowed: a case file path or one "
                     f"of {', '.join(cases) or 'none'}")


def bundled_studies() -> dict:
    """{name: path} of the study files shipped with the package (studies/*.toml)."""
    return {p.stem: p for p in sorted(Path(__file__).resolve().parent.glob("*.toml"))}


def resolve_study(text) -> str:
    """A study argument: a study file, or a bundled study's name (with or without .toml)."""
    return resolve_file(text, bundled_studies())


def load_study(path) -> Study:
    """Read and check a study file: every run's case is resolved here, so a bad level fails
    before anything runs (StudyError names the key, the value and what is allowed)."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_bytes().decode("utf-8"))
    except FileNotFoundError:
        raise StudyError(f"study file {str(path)!r} does not exist; allowed: a study file, or a bundled study's "
                         f"name ({', '.join(bundled_studies()) or 'none'})") from None
    except (IsADirectoryError, PermissionError, UnicodeDecodeError) as exc:
        raise StudyError(f"study file {str(path)!r} cannot be read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"{path}: not valid TOML ({exc})") from None
    for key in raw:
        if key not in STUDY_KEYS:
            raise StudyError(f"{path}: unknown key {key!r}; allowed: {', '.join(sorted(STUDY_KEYS))}")
    if not isinstance(raw.get("base"), str):
        raise StudyError(f"{path}: key 'base' has value {raw.get('base')!r}; allowed: a case file path "
                         "(relative to the study file) or a bundled case's name")
    base = base_case(path, raw["base"])
    try:
        base_text = base.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise StudyError(f"{path}: key 'base' has value {raw['base']!r}, which cannot be read ({exc})") from None
    solvers = raw.get("solvers", list(SOLVERS))
    if not isinstance(solvers, list) or not solvers or any(s not in SOLVERS for s in solvers) \
            or len(set(solvers)) != len(solvers):
        raise StudyError(f"{path}: key 'solvers' has value {solvers!r}; allowed: a list of distinct "
                         f"{' and '.join(map(repr, SOLVERS))}")
    t_end = raw.get("t_end")
    if t_end is not None and not isinstance(t_end, (str, int, float)):
        raise StudyError(f"{path}: key 't_end' has value {t_end!r}; allowed: a time such as \"1 us\"")
    metrics = raw.get("metrics", list(DEFAULT_METRICS))
    if not isinstance(metrics, list) or not metrics or not all(isinstance(m, str) for m in metrics):
        raise StudyError(f"{path}: key 'metrics' has value {metrics!r}; allowed: a list of history columns "
                         "such as \"p8.ur\"")
    metric_time = raw.get("metric_time")
    if metric_time is not None:
        try:
            metric_time = to_internal(metric_time, "time")
        except UnitError as exc:
            raise StudyError(f"{path}: key 'metric_time' has value {metric_time!r}; {exc}; "
                             "allowed: a time such as \"1 us\"") from None
    factors_raw = raw.get("factors", {})
    if not isinstance(factors_raw, dict):
        raise StudyError(f"{path}: key 'factors' has value {factors_raw!r}; allowed: a table of dotted case keys")
    factors = []
    for key, levels in factors_raw.items():
        if isinstance(levels, dict):   # a dotted key written unquoted: [factors] sph.resolution = [...]
            raise StudyError(f"{path}: factor {key!r} is a table; write dotted case keys quoted, "
                             f"e.g. \"{key}.<name>\" = [levels]")
        _check_factor_key(path, key, "factor")
        if not isinstance(levels, list) or not levels:
            raise StudyError(f"{path}: factor {key!r} has value {levels!r}; allowed: a non-empty list of levels")
        factors.append((key, tuple(levels)))
    if not any(applies(k, s) for k, _ in factors for s in solvers) and factors:
        raise StudyError(f"{path}: no factor applies to the solvers {solvers!r}")
    rows = _one_at_a_time(path, raw.get("one_at_a_time", {}), solvers)
    members, perturbation = _ensemble(path, raw.get("ensemble"))
    study = Study(path=path, name=str(raw.get("name", path.stem)), base=base, base_text=base_text,
                  solvers=tuple(solvers), t_end=t_end, metrics=tuple(metrics), metric_time=metric_time,
                  factors=tuple(factors), one_at_a_time=rows, members=members, perturbation=perturbation,
                  controls=_controls(path, raw.get("controls"), rows))
    cases = {}
    for spec in study.runs():
        try:
            cases[spec] = study.case_of(spec)
        except CaseError as exc:
            where = f"row {spec.row!r}" if spec.row else f"run with {dict(spec.levels)}"
            raise StudyError(f"{path}: the {spec.solver} {where}: {exc}") from None
    _check_sweeps(study, cases)
    return study


def control_of(row: str) -> str | None:
    """The control a one-at-a-time row `control_NAME_resK` belongs to (None: not a control)."""
    if not row.startswith("control_"):
        return None
    return row[len("control_"):].rsplit("_res", 1)[0]


def _controls(path, raw, rows) -> tuple:
    """The [controls] table, checked against the rows it declares (module docstring)."""
    if raw is None:
        return ()
    if not isinstance(raw, dict):
        raise StudyError(f"{path}: key 'controls' has value {raw!r}; allowed: a table of named controls, e.g. "
                         "[controls] tension = { kind = \"model\", must_fail = [\"validation.p8.ur\"] }")
    by_control = {}
    for name, changes in rows:
        control = control_of(name)
        if control is not None:
            by_control.setdefault(control, []).append((name, dict(changes)))
    undeclared = sorted(set(by_control) - set(raw))
    if undeclared:
        raise StudyError(f"{path}: rows of the control(s) {', '.join(undeclared)} are not declared in [controls]; "
                         "allowed: every control_NAME_resK row's NAME declared there")
    out = []
    for name, entry in raw.items():
        where = f"{path}: [controls] {name!r}"
        if not isinstance(entry, dict) or set(entry) - CONTROL_KEYS or "kind" not in entry or "must_fail" not in entry:
            raise StudyError(f"{where} has value {entry!r}; allowed: a table with kind and must_fail (and "
                             "optionally sweep)")
        if entry["kind"] not in CONTROL_KINDS:
            raise StudyError(f"{where}: key 'kind' has value {entry['kind']!r}; allowed: "
                             f"{' or '.join(map(repr, CONTROL_KINDS))}")
        must = entry["must_fail"]
        if not (must == "any" or (isinstance(must, list) and all(isinstance(g, str) for g in must))):
            raise StudyError(f"{where}: key 'must_fail' has value {must!r}; allowed: \"any\" or a list of gate ids")
        if name not in by_control:
            raise StudyError(f"{where} has no rows; allowed: a control with one-at-a-time rows "
                             f"control_{name}_resK")
        for row, changes in by_control[name]:
            model = [k for k in changes if k.split(".", 1)[0] not in SOLVERS + ("ensemble",)]
            if entry["kind"] == "model" and not model:
                raise StudyError(f"{path}: row {row!r} of the model control {name!r} changes no model key; "
                                 "allowed: a row that changes a physical key (outside [sph] and [fem])")
            if entry["kind"] == "model" and any(k.split(".", 1)[0] == "fem" for k in changes):
                raise StudyError(f"{path}: row {row!r} of the model control {name!r} changes an FEM key; a "
                                 "model-error control changes the SPH only")
            if entry["kind"] == "discretisation" and model:
                raise StudyError(f"{path}: row {row!r} of the discretisation control {name!r} changes the model "
                                 f"key(s) {', '.join(model)}; allowed: numerical keys only, or kind = \"model\"")
        sweep = entry.get("sweep")
        if sweep is not None:
            if (not isinstance(sweep, dict) or set(sweep) != {"key", "factor"} or sweep["key"] not in parameters()
                    or isinstance(sweep["factor"], bool) or not isinstance(sweep["factor"], (int, float))
                    or not sweep["factor"] > 0):
                raise StudyError(f"{where}: key 'sweep' has value {sweep!r}; allowed: "
                                 "{ key = \"<case key>\", factor = <number > 0> }")
        out.append((name, dict(entry)))
    return tuple(out)


def _check_sweeps(study, cases):
    """Each row of a sweep's control sets its key to the declared factor × the base value."""
    controls = dict(study.controls)
    base = load_case(study.base)
    for spec, case in cases.items():
        entry = controls.get(control_of(spec.row) or "")
        if not entry or "sweep" not in entry:
            continue
        key, factor = entry["sweep"]["key"], float(entry["sweep"]["factor"])
        if abs(case[key] / base[key] - factor) > 1e-5 * factor:
            raise StudyError(f"{study.path}: row {spec.row!r} sets {key} to {case[key]:.6g}, "
                             f"{case[key] / base[key]:.6g} of the base case's {base[key]:.6g}; its control declares "
                             f"the factor {factor:g}")


def _ensemble(path, raw) -> tuple:
    """(members, perturbation or None) of the [ensemble] table; (0, None) without one."""
    if raw is None:
        return 0, None
    if not isinstance(raw, dict):
        raise StudyError(f"{path}: key 'ensemble' has value {raw!r}; allowed: a table such as [ensemble] members = 10")
    for key in raw:
        if key not in ENSEMBLE_TABLE_KEYS:
            raise StudyError(f"{path}: [ensemble] has unknown key {key!r}; allowed: "
                             f"{', '.join(sorted(ENSEMBLE_TABLE_KEYS))}")
    members = raw.get("members")
    if isinstance(members, bool) or not isinstance(members, int) or members < 1:
        raise StudyError(f"{path}: [ensemble] key 'members' has value {members!r}; allowed: an integer >= 1")
    perturbation = raw.get("perturbation")
    size = parameters()["ensemble.perturbation"]      # the case key it sets, and its bounds
    if perturbation is not None and (isinstance(perturbation, bool) or not isinstance(perturbation, (int, float))
                                     or not size.check(perturbation)):
        raise StudyError(f"{path}: [ensemble] key 'perturbation' has value {perturbation!r}; allowed: "
                         f"{size.allowed} (spacings)")
    return members, None if perturbation is None else float(perturbation)


def _check_factor_key(path, key, what):
    if key not in parameters():
        raise StudyError(f"{path}: {what} {key!r} is not a case key; allowed: any key of "
                         "`jetbench keys`, e.g. \"sph.resolution\"")
    if key.endswith(".t_end"):
        raise StudyError(f"{path}: {what} {key!r}: the end time is the study's key 't_end'")


def _one_at_a_time(path, raw, solvers) -> tuple:
    """The [one_at_a_time] table: {row name: {dotted case key: value}}, checked."""
    if not isinstance(raw, dict):
        raise StudyError(f"{path}: key 'one_at_a_time' has value {raw!r}; allowed: a table of named rows, "
                         "e.g. tension = { \"material.pressure_cutoff\" = -inf }")
    rows = []
    for name, changes in raw.items():
        if not re.fullmatch(r"[A-Za-z0-9_.+-]+", name):
            raise StudyError(f"{path}: one_at_a_time row {name!r}: allowed names are letters, digits and _ . + -")
        if not isinstance(changes, dict) or not changes:
            raise StudyError(f"{path}: one_at_a_time row {name!r} has value {changes!r}; allowed: a non-empty "
                             "inline table of dotted case keys, e.g. { \"sph.kernel\" = \"cubic_spline\" }")
        for key, value in changes.items():
            if isinstance(value, dict):
                raise StudyError(f"{path}: one_at_a_time row {name!r}: key {key!r} is a table; a dotted "
                                 "name written unquoted makes one: quote row names and case keys that hold a dot")
            _check_factor_key(path, key, f"one_at_a_time row {name!r}: key")
        if not any(all(applies(k, s) for k in changes) for s in solvers):
            raise StudyError(f"{path}: one_at_a_time row {name!r} changes {sorted(changes)}, which together "
                             f"apply to none of the solvers {solvers!r}")
        rows.append((name, tuple(changes.items())))
    return tuple(rows)
