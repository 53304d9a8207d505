"""Evaluate the declared checks (tolerances.toml) on run records (design §6, §7).

A run is identified by its record only: method, case, resolution (SPH) and histories come
from the files, so any code that writes the record format can be checked.
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

from impact.probes import arrival_lag, arrival_time, bottom_centre_probe, plateau_pressure
from impact.solvers import SOLVERS

from .convergence import convergence_of
from .metrics import energy_error, on_common_times, peak_time_difference, relative_peak_difference, sprague_geers
from .quantities import CONVERGENCE_QUANTITIES, spacing_of
from .runs import fem_levels
from .validation import NUMBER_FIELDS, validate

TOLERANCES = Path(__file__).parent.parent / "tolerances.toml"      # comparisons/tolerances.toml


@dataclasses.dataclass
class Result:
    id: str
    kind: str
    run: str
    value: float | None
    limit: float | None
    status: str          # PASS | FAIL | INCONCLUSIVE | NOT RUN | NOT EVALUATED
    rationale: str
    detail: str = ""
    # A validation entry's numbers (comparisons/vv/validation.py), so that checks.json can be
    # judged without its words: E, U_val, U_S, U_D relative to `scale`, U_max, the levels'
    # classes, and whether the methods are detectably different (|E| > U_val).
    quantity: str | None = None
    probe: str | None = None
    window: list | None = None
    E: float | None = None
    U_val: float | None = None
    U_max: float | None = None
    U_S: float | None = None
    U_D: float | None = None
    class_S: str | None = None
    class_D: str | None = None
    detectably_different: bool | None = None
    scale: float | None = None

    @property
    def verdict(self) -> str:
        return self.status

    def record(self) -> dict:
        """The entry as checks.json keeps it (a validation entry with its numbers and verdict)."""
        out = dataclasses.asdict(self)
        if self.measure_is_validation:
            out["verdict"] = self.status
        else:
            for key in VALIDATION_FIELDS:
                out.pop(key)
        return out

    @property
    def measure_is_validation(self) -> bool:
        return self.quantity is not None

    @property
    def fails_check(self):
        # NOT RUN: a check for one SPH resolution when no run at that resolution was given
        # (the CI's short form has no resolution 4); it is listed, and fails nothing.
        return self.kind == "gate" and self.status not in ("PASS", "NOT RUN")


def load_tolerances(path=TOLERANCES) -> dict:
    return tomllib.loads(Path(path).read_text())


def _relative(value, reference):
    return abs(value / reference - 1.0)


# --- Measures of one run: (value, detail) of a record against its exact value ---------------

def _mass(entry, run, case):
    exact = case.rho0 * math.pi * case.radius**2 * case.height
    m = run.summary["mass_total"]
    return _relative(m, exact), f"{m:.7g} g against {exact:.7g} g"


def _energy(entry, run, case):
    h = run.history
    return energy_error(h["t"], h["energy.total"]), f"over 0–{h['t'].iloc[-1]:.4g} µs"


def _hourglass(entry, run, case):
    h = run.history
    if "energy.hourglass" not in h:
        raise KeyError("no energy.hourglass column")
    sig = h["energy.internal"] > 1e-3 * h["energy.total"].iloc[0]
    ratio = (h.loc[sig, "energy.hourglass"] / h.loc[sig, "energy.internal"]).max()
    return float(ratio), "largest hourglass/internal energy"


def _plateau(entry, run, case):
    h = run.history
    probe = bottom_centre_probe(case.probes)
    p = plateau_pressure(h["t"], h[f"{probe}.p"], case.radius, case["material.eos.C"])
    exact = case.water_hammer_pressure()
    return _relative(p, exact), f"{p:.5g} Mbar at {probe} against ρ0·Us·u = {exact:.5g}"


def _arrival(entry, run, case):
    """The FEM's arrival: the half-maximum time against z0/Us."""
    h, probe = run.history, entry["probe"]
    z0 = run.summary["probes"][probe]["z0"]
    Us = case.shock_speed()
    t_arr = arrival_time(h["t"], h[f"{probe}.p"], z0, Us)
    return _relative(t_arr, z0 / Us), f"{t_arr:.4g} µs against z0/Us = {z0 / Us:.4g} µs"


# The measures an entry of tolerances.toml may name for one run (applies = "sph" | "fem").
# The SPH's arrival is judged against the FEM's history (_sph_arrival_results), and the pair
# measures (validation, verification, approach) by evaluate itself.
RUN_MEASURES = {"mass": _mass, "energy": _energy, "hourglass": _hourglass, "plateau": _plateau,
                "arrival": _arrival}
PAIR_MEASURES = ("validation", "verification", "approach")


def _sph_arrival_results(entry, base, targets, fem, case) -> list[Result]:
    """The SPH arrival check (design §7): |τ|, the lag of best correlation of the SPH probe's
    pressure with the FEM's over [0, 2z/Us], against limit = "kernel", the kernel support's
    travel time 2h0/Us. A front the correlation does not resolve (peak correlation below the
    entry's min_correlation, or no pressure rise in the window) cannot be evaluated: the gate
    is NOT EVALUATED, which fails like a FAIL."""
    probe = entry["probe"]
    if not targets:
        return [Result(run="—", value=None, limit=None, status="NOT EVALUATED", detail="no sph run", **base)]
    if fem is None:
        return [Result(run=run.label, value=None, limit=None, status="NOT EVALUATED",
                       detail=f"needs a FEM run (the reference history of {probe})", **base) for run in targets]
    results = []
    Us = case.shock_speed()
    for run in targets:
        try:
            if entry["limit"] != "kernel":
                raise ValueError(f"limit {entry['limit']!r}; an SPH arrival's limit is \"kernel\" (2h0/Us)")
            min_corr = float(entry["min_correlation"])
            h0 = float(run.summary["h0"])
            limit = 2.0 * h0 / Us
            z_sph, z_fem = run.summary["probes"][probe]["z0"], fem.summary["probes"][probe]["z0"]
            column = f"{probe}.p"
            hs, hf = run.history, fem.history
            # The window is the reference's: [0, 2z/Us] at the FEM probe's height.
            tau, corr = arrival_lag(hf["t"], hf[column], hs["t"], hs[column], z_fem, Us)
        except (KeyError, ValueError) as exc:
            results.append(Result(run=run.label, value=None, limit=None, status="NOT EVALUATED",
                                  detail=f"cannot evaluate: {exc}", **base))
            continue
        width = 2.0 * z_fem / Us
        rise = float(hs.loc[hs["t"] <= width, column].max())
        value = abs(tau)
        detail = (f"τ = {tau:+.4f} µs (SPH {'later' if tau >= 0 else 'earlier'} than {fem.label}), correlation "
                  f"{corr:.3f} of {column} over 0–{width:.4g} µs; limit = 2h0/Us = 2 × {h0:.4g} cm / "
                  f"{Us:.5g} cm/µs = {limit:.4g} µs")
        if abs(z_sph - z_fem) > 1e-9 * z_fem:
            detail += (f"; the SPH probe particle starts at z = {z_sph:.4g} cm, the FEM probe at {z_fem:.4g} cm "
                       f"({(z_sph - z_fem) / Us:+.4f} µs of shock travel, inside τ)")
        reasons = []
        if corr < min_corr:
            reasons.append(f"peak correlation {corr:.3f} < {min_corr:g}")
        if not rise > 0.0:
            reasons.append(f"the SPH pressure does not rise over 0–{width:.4g} µs (max {rise:.3g} Mbar)")
        if reasons:
            # A lag read off a front the correlation does not resolve measures nothing: the
            # gate says it cannot evaluate (and so fails make check), never PASS on noise.
            results.append(Result(run=run.label, value=value, limit=limit, status="NOT EVALUATED",
                                  detail=f"cannot evaluate: front not resolved: {'; '.join(reasons)}. {detail}",
                                  **base))
            continue
        results.append(Result(run=run.label, value=value, limit=limit, status="PASS" if value <= limit else "FAIL",
                              detail=detail, **base))
    return results


def agreement(sph_run, fem_run, column, window):
    """Sprague–Geers (M, P, C), peak difference and peak-time difference of SPH against FEM."""
    hf, hs = fem_run.history, sph_run.history
    t, m, c = on_common_times(hf["t"], hf[column], hs["t"], hs[column], window)
    M, P, C = sprague_geers(t, m, c)
    return {"M": M, "P": P, "C": C, "peak": relative_peak_difference(t, m, c),
            "peak_time": peak_time_difference(t, m, c), "window": (float(t[0]), float(t[-1]))}


def evaluate(case, runs, tolerances=None, min_levels=None) -> list[Result]:
    """Every check of tolerances.toml on `runs` (the SPH and FEM levels). A validation gate
    needs each method's `min_levels` levels (default: the entry's own `levels`); with fewer it
    is NOT RUN (CI's short runs), which fails nothing."""
    tol = tolerances or load_tolerances()
    window = tuple(tol["window"]["compare"])
    fem_all = fem_levels(runs)
    fem = fem_all[0] if fem_all else None     # the finest mesh is the reference
    sph_all = [r for r in runs if r.method == "sph"]
    results = []
    for entry in tol["check"]:
        measure, kind, applies = entry["measure"], entry["kind"], entry["applies"]
        base = dict(id=entry["id"], kind=kind, rationale=entry["rationale"])
        if applies in SOLVERS:
            targets = [r for r in runs if r.method == applies]
            if "resolution" in entry and applies == "sph":
                targets = [r for r in targets if r.resolution == int(entry["resolution"])]
            if measure not in RUN_MEASURES:
                raise KeyError(f"{entry['id']}: unknown measure {measure!r}; allowed: {', '.join(RUN_MEASURES)}")
            if applies == "sph" and measure == "arrival":
                results.extend(_sph_arrival_results(entry, base, targets, fem, case))
                continue
            if not targets:
                results.append(Result(run="—", value=None, limit=entry["limit"],
                                      status="NOT RUN" if "resolution" in entry and sph_all else "NOT EVALUATED",
                                      detail=f"no {applies} run" + (f" at resolution {entry['resolution']} given" if "resolution" in entry else ""), **base))
            for run in targets:
                try:
                    value, detail = RUN_MEASURES[measure](entry, run, case)
                    status = "PASS" if value <= entry["limit"] else "FAIL"
                except (KeyError, ValueError) as exc:
                    value, detail, status = None, f"cannot evaluate: {exc}", "NOT EVALUATED"
                # A gate that holds from a declared spacing down: coarser levels (there for
                # the convergence study) are judged the same and shown as findings.
                run_kind = kind
                if "max_spacing" in entry and spacing_of(run.summary) > entry["max_spacing"] * (1 + 1e-9):
                    run_kind = "finding"
                    detail += f"; spacing {spacing_of(run.summary):.4g} cm is coarser than this gate's {entry['max_spacing']} cm"
                results.append(Result(run=run.label, value=value, limit=entry["limit"], status=status,
                                      detail=detail, **dict(base, kind=run_kind)))
            continue
        # SPH against FEM.
        if measure in ("validation", "verification"):
            results.append(_validation_result(entry, base, sph_all, fem_all, case, tol["convergence"], min_levels))
            continue
        if measure == "approach":
            results.append(_approach_result(entry, base, sph_all, fem, entry["column"], window))
            continue
        raise KeyError(f"{entry['id']}: unknown measure {measure!r}; allowed: {', '.join(PAIR_MEASURES)}")
    return results


def _validation_result(entry, base, sph_runs, fem_runs, case, settings, min_levels=None) -> Result:
    """A V&V 20 gate (comparisons/vv/validation.py): `validation:KEY`, the finest SPH against the
    finest FEM, or `verification:KEY`, the finest SPH against the exact value (the plateau
    against ρ0·Us·u), each method's uncertainty from its levels."""

    kind_of, key = entry["measure"], entry["quantity"]
    label, scale, unit, _ = CONVERGENCE_QUANTITIES[key]
    need = int(entry.get("levels", 3) if min_levels is None else min_levels)
    groups = [("SPH", sph_runs)] + ([("FEM", fem_runs)] if kind_of == "validation" else [])
    short = [f"{name} has {len(g)}" for name, g in groups if len(g) < need]
    if short:
        return Result(run="—", value=None, limit=None, status="NOT RUN",
                      detail=f"needs {need} levels per method ({'; '.join(short)})", **base)
    try:
        S = convergence_of(sph_runs, case, key, settings, "sph")
        D = convergence_of(fem_runs, case, key, settings, "fem") if kind_of == "validation" else None
    except (KeyError, ValueError) as exc:
        return Result(run="—", value=None, limit=None, status="NOT EVALUATED", detail=f"cannot evaluate: {exc}", **base)
    exact = case.water_hammer_pressure() if kind_of == "verification" else None
    v = validate(S, D, float(entry["u_max"]), exact=exact, scale=scale, unit=unit)
    run = f"SPH {len(S.values)} levels vs " + (f"FEM {len(D.values)} levels" if D else "exact")
    result = Result(run=run, value=None if v.E is None else abs(v.E), limit=v.U_max, status=v.verdict,
                    detail=v.detail, **base)
    return with_numbers(result, v, key, *QUANTITY_WHERE.get(key, (None, None)))


# Where each headline quantity sits on the curves (comparisons/tolerances.toml [curves]): its
# probe and the window its time mean or end value belongs to.
QUANTITY_WHERE = {"p8.ur": ("p8", (5.0, 10.95)), "p8.vr_1_5": ("p8", (1.0, 5.0)),
                  "p8.ring.ur": ("p8.ring", (5.0, 10.95)), "ke.ratio": (None, (0.0, 10.95)),
                  "plateau": ("p1", None)}


def _approach_result(entry, base, sph_runs, fem, column, window) -> Result:
    """The approach is monotone: the Sprague–Geers C of each SPH level against the finest FEM
    does not grow from one level to the next finer one."""
    if fem is None or len(sph_runs) < 2:
        return Result(run="—", value=None, limit=None, status="NOT EVALUATED",
                      detail="needs a FEM run and two SPH levels", **base)

    levels = sorted(sph_runs, key=lambda r: -spacing_of(r.summary))     # coarse to fine
    try:
        cs = [agreement(r, fem, column, window)["C"] for r in levels]
    except (KeyError, ValueError) as exc:
        return Result(run="—", value=None, limit=None, status="NOT EVALUATED", detail=f"cannot evaluate: {exc}", **base)
    growth = max(b / a for a, b in zip(cs, cs[1:]))
    path = " → ".join(f"{spacing_of(r.summary):.4g} cm: {c:.3f}" for r, c in zip(levels, cs))
    return Result(run=f"SPH {len(levels)} levels vs {fem.label}", value=growth, limit=1.0,
                  status="PASS" if growth <= 1.0 else "FAIL",
                  detail=f"C of {column} against the finest FEM, coarse to fine: {path}; largest ratio of "
                         f"successive C {growth:.3f}", **base)


VALIDATION_FIELDS = ("quantity", "probe", "window") + NUMBER_FIELDS


def with_numbers(result: Result, v, quantity, probe=None, window=None) -> Result:
    """`result` with the numbers of the Validation `v` (comparisons/vv/validation.py)."""
    n = v.numbers()
    n.pop("verdict")
    return dataclasses.replace(result, quantity=quantity, probe=probe, window=None if window is None else list(window),
                               **n)


CONTROL_PREFIX = "control_"


def control_name(row: str) -> str | None:
    """A study row `control_NAME_resK` belongs to the negative control NAME (None: not one)."""
    if not row.startswith(CONTROL_PREFIX):
        return None
    return row[len(CONTROL_PREFIX):].rsplit("_res", 1)[0]


def group_controls(rows):
    """({control: [its SPH runs]}, {control: [why a level has no run]}) of a study's rows
    (comparisons/report/study_section.py: records); a level whose run failed has no run."""
    controls, failed = {}, {}
    for name, run, other in rows or []:
        control = control_name(name)
        if control is None:
            continue
        if run is None:
            failed.setdefault(control, []).append(f"{name}: {other}")
            controls.setdefault(control, [])
        else:
            controls.setdefault(control, []).append(run)
    return controls, failed


DEFAULT_CONTROL = {"kind": "discretisation", "must_fail": "any"}


def negative_controls(case, controls: dict, fem_runs, tolerances=None, min_levels=None, declared=None) -> dict:
    """{control: [Result]}: the validation gates (validation.* and verification.*) of each
    control's SPH levels against the FEM levels, as the gates judge the SPH. `declared`:
    {control: its [controls] entry} (studies/spec.py; a control not declared is a
    discretisation control). A control whose physical model differs from the FEM's must be
    declared kind = "model": every other comparison of two models is refused (ValueError)."""
    from .models import model_difference, physical_model

    tol = tolerances or load_tolerances()
    declared = declared or {}
    entries = [e for e in tol["check"] if e["measure"] in ("validation", "verification")]
    reference_model = physical_model(fem_runs[0].summary) if fem_runs else None
    out = {}
    for name, runs in controls.items():
        kind = declared.get(name, DEFAULT_CONTROL)["kind"]
        for run in runs:
            diff = model_difference(physical_model(run.summary), reference_model) if reference_model else None
            if diff and kind != "model":
                raise ValueError(f"control {name}: {run.path} solves another physical model than the FEM ({diff}); "
                                 "only a control declared kind = \"model\" in its study's [controls] is compared "
                                 "across models")
        out[name] = [_validation_result(e, dict(id=e["id"], kind=e["kind"], rationale=e["rationale"]), runs, fem_runs,
                                        case, tol["convergence"], min_levels) for e in entries]
    return out


def control_outcome(name, results, failed=None, declared=None):
    """Whether a control did what its declaration asks (studies/spec.py [controls]): True or
    False for a control that must FAIL ("any": some gate, or a level failed outright by its own
    run checks; a list: every gate named), None for one reported with whatever verdict it gets."""
    entry = (declared or {}).get(name, DEFAULT_CONTROL)
    must = entry["must_fail"]
    statuses = {r.id: r.status for r in results}
    if must == "any":
        return any(s == "FAIL" for s in statuses.values()) or bool((failed or {}).get(name))
    if not must:
        return None
    return all(statuses.get(g) == "FAIL" for g in must)


def must_fail_text(entry) -> str:
    """What a [controls] declaration asks, in words for the report's table: "some gate" for
    "any", the gate ids of a list, "— (reported)" for an empty list (studies/spec.py)."""
    must = entry["must_fail"]
    if must == "any":
        return "some gate"
    return ", ".join(must) or "— (reported)"


def controls_caught(results: dict, failed: dict | None = None, declared=None) -> dict:
    """{control: control_outcome}: True or False where a control must FAIL, None where it is
    reported as it is."""
    failed = failed or {}
    return {name: control_outcome(name, rs, failed, declared) for name, rs in results.items()}


def resolving_power(declared, gate_results: dict, curve_results: dict | None = None, unchanged_gates=None,
                    unchanged_curves=None) -> dict | None:
    """The smallest model change the gates detect: of the declared sweep controls (each a
    factor on one key), the smallest |1 − factor| whose levels some gate FAILs, and the same
    for the curve matrix; with each step's outcome. None without a sweep.

    A FAIL detects the change only where the unchanged SPH family (`unchanged_gates`,
    `unchanged_curves`: its Results on the same reference) PASSes the same quantity: a gate
    that does not pass the unchanged model cannot tell its change (design §6, "Negative
    controls"). FAILs where the unchanged family does not PASS are kept apart, as
    `*_not_counted`. Without the unchanged family's results every FAIL counts."""
    def passes(results):
        return None if results is None else {r.id for r in results if r.status == "PASS"}

    base_gates, base_curves = passes(unchanged_gates), passes(unchanged_curves)
    sweep = [(name, e["sweep"]) for name, e in (declared or {}).items() if e.get("sweep") and name in gate_results]
    if not sweep:
        return None
    steps = []
    for name, sw in sorted(sweep, key=lambda item: abs(1.0 - float(item[1]["factor"]))):
        step = {"control": name, "key": sw["key"], "change": float(sw["factor"]) - 1.0}
        for field, found, base in (("gates", gate_results[name], base_gates),
                                   ("curves", (curve_results or {}).get(name, []), base_curves)):
            failed = [r.id for r in found if r.status == "FAIL"]
            step[f"{field}_failed"] = [i for i in failed if base is None or i in base]
            step[f"{field}_not_counted"] = [i for i in failed if base is not None and i not in base]
        steps.append(step)

    def smallest(field):
        found = [s for s in steps if s[field]]
        if not found:
            return None
        first = found[0]
        # Monotone when every larger change is detected too.
        larger = [s for s in steps if abs(s["change"]) > abs(first["change"])]
        return {"change": first["change"], "control": first["control"], "monotone": all(s[field] for s in larger)}
    return {"key": steps[0]["key"], "steps": steps, "gates": smallest("gates_failed"), "curves": smallest("curves_failed")}


def failing_gates(results):
    return [r for r in results if r.fails_check]


def format_table(results) -> str:
    """Markdown table: check, kind, run, value, limit, status, why."""
    rows = ["| check | kind | run | value (validation: \\|E\\|) | limit (validation: U_max) | result | detail | "
            "why this limit |", "|---|---|---|---|---|---|---|---|"]
    for r in results:
        value = "—" if r.value is None else f"{r.value:.4g}"
        limit = "—" if r.limit is None else f"{r.limit:.4g}"
        rows.append(f"| {r.id} | {r.kind} | {r.run} | {value} | {limit} | **{r.status}** | {r.detail} | {r.rationale} |")
    return "\n".join(rows)
