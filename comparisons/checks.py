"""Evaluate the declared checks (tolerances.toml) on run records (design §6, §7).

A run is identified by its record only: method, case, resolution (SPH) and histories come
from the files, so any code that writes the record format can be checked.
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path


from impact.contract import FINISHED_STATUSES
from impact.probes import arrival_lag, arrival_time, bottom_centre_probe, plateau_pressure
from impact.records import RecordError, check_snapshots, read_history, read_snapshots, read_summary
from impact.solvers import SOLVERS

from .quantities import spacing_of
from .metrics import energy_error, on_common_times, peak_time_difference, relative_peak_difference, sprague_geers

TOLERANCES = Path(__file__).with_name("tolerances.toml")


@dataclasses.dataclass
class Run:
    label: str
    method: str
    path: Path
    summary: dict
    history: object
    resolution: int | None

    @property
    def snapshots(self):
        return read_snapshots(self.path)     # every listed file exists (load_run checked)


@dataclasses.dataclass
class Result:
    id: str
    kind: str
    run: str
    value: float | None
    limit: float | None
    status: str          # PASS | FAIL | NOT EVALUATED
    rationale: str
    detail: str = ""

    @property
    def fails_check(self):
        # NOT RUN: a check for one SPH resolution when no run at that resolution was given
        # (the CI's short form has no resolution 4); it is listed, and fails nothing.
        return self.kind == "gate" and self.status not in ("PASS", "NOT RUN")




def load_run(path, expected_method=None) -> Run:
    path = Path(path)
    summary = read_summary(path)
    if expected_method and summary["method"] != expected_method:
        raise RecordError(f"{path}: a {summary['method']} record where a {expected_method} record was expected")
    if summary["status"] not in FINISHED_STATUSES:
        raise RecordError(f"{path}: status {summary['status']!r} ({summary['message']}); a comparison needs a "
                          f"finished run ({' or '.join(FINISHED_STATUSES)}): resume it (--resume) or run it again")
    # Validated: a gate is never computed on part of a run, nor a figure drawn without a line.
    history = read_history(path, summary)
    check_snapshots(path)
    resolution = None
    if summary["method"] == "sph":
        resolution = int(summary.get("resolved_case", {}).get("values", {}).get("sph.resolution", 1))
        label = f"SPH res {resolution} ({summary.get('n_particles', '?')} particles)"
    else:
        label = f"FEM ({summary.get('n_elements', '?')} elements)"
    return Run(label, summary["method"], path, summary, history, resolution)


def is_physical_key(key: str) -> bool:
    """A key of the physical model (geometry, impact, material, material.eos): not the name,
    not a solver's setting."""
    return key != "name" and not key.startswith(("sph.", "fem."))


def physical_model(summary) -> dict:
    """The physical model a record solves: its resolved case's physical keys, as stored in
    JSON (an infinite float as the string "-inf" or "inf"). For a case file itself, pass
    {"resolved_case": case.to_dict()}."""
    try:
        values = summary["resolved_case"]["values"]
    except (KeyError, TypeError):
        raise RecordError("the record has no resolved_case: its physical model is unknown, "
                          "so it cannot be compared with anything; run it again") from None
    return {k: v for k, v in values.items() if is_physical_key(k)}


def _as_number(value):
    """A JSON number (not a bool), or an infinity written as a string, as a float; else None."""
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        return float(value)
    if value in ("-inf", "inf"):
        return float(value)
    return None


def _same_value(a, b) -> bool:
    x, y = _as_number(a), _as_number(b)
    if x is not None and y is not None:
        # Internal-unit floats from the same case file agree to the last bits; 1e-12 allows
        # only the rounding of a unit conversion done in another order.
        return x == y or math.isclose(x, y, rel_tol=1e-12, abs_tol=0.0)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same_value(u, v) for u, v in zip(a, b))
    return type(a) is type(b) and a == b


def model_difference(there: dict, here: dict) -> str | None:
    """The first physical key (sorted) where two models differ, as "key 'K' is A there and B
    here", or None when they are the same model. A key that one model lacks is a difference."""
    def show(model, key):
        return repr(model[key]) if key in model else "absent"
    for key in sorted(set(there) | set(here)):
        if key not in there or key not in here or not _same_value(there[key], here[key]):
            return f"key {key!r} is {show(there, key)} there and {show(here, key)} here"
    return None


def one_physical_model(case, case_label, runs) -> str | None:
    """Why these runs cannot be compared (design §6: records of different physical models are
    never compared), or None. The first run is compared with the case file, every other run
    with the first, so all of them with each other and with the case; the message names the
    two sides and the first key that differs."""
    anchor = (case_label, physical_model({"resolved_case": case.to_dict()}))
    for i, run in enumerate(runs):
        try:
            model = physical_model(run.summary)
        except RecordError as exc:
            return f"{run.path}: {exc}"
        diff = model_difference(model, anchor[1])
        if diff:
            return f"{run.path} solves a different physical model than {anchor[0]}: {diff}; comparisons need one model"
        if i == 0:
            anchor = (run.path, model)
    return None


def fem_levels(runs) -> list:
    """The FEM runs, finest mesh first: the first is the reference the SPH is compared with."""
    return sorted((r for r in runs if r.method == "fem"), key=lambda r: spacing_of(r.summary))


def load_tolerances(path=TOLERANCES) -> dict:
    return tomllib.loads(Path(path).read_text())


def _relative(value, reference):
    return abs(value / reference - 1.0)


def _run_measure(measure, run, case):
    h, s = run.history, run.summary
    if measure == "mass":
        exact = case.rho0 * math.pi * case.radius**2 * case.height
        return _relative(s["mass_total"], exact), f"{s['mass_total']:.7g} g against {exact:.7g} g"
    if measure == "energy":
        return energy_error(h["t"], h["energy.total"]), f"over 0–{h['t'].iloc[-1]:.4g} µs"
    if measure == "hourglass":
        if "energy.hourglass" not in h:
            raise KeyError("no energy.hourglass column")
        sig = h["energy.internal"] > 1e-3 * h["energy.total"].iloc[0]
        ratio = (h.loc[sig, "energy.hourglass"] / h.loc[sig, "energy.internal"]).max()
        return float(ratio), "largest hourglass/internal energy"
    if measure == "plateau":
        probe = bottom_centre_probe(case.probes)
        p = plateau_pressure(h["t"], h[f"{probe}.p"], case.radius, case["material.eos.C"])
        return _relative(p, case.water_hammer_pressure()), f"{p:.5g} Mbar at {probe} against ρ0·Us·u = {case.water_hammer_pressure():.5g}"
    if measure.startswith("arrival:"):
        probe = measure.split(":", 1)[1]
        z0 = s["probes"][probe]["z0"]
        Us = case.shock_speed()
        t_arr = arrival_time(h["t"], h[f"{probe}.p"], z0, Us)
        return _relative(t_arr, z0 / Us), f"{t_arr:.4g} µs against z0/Us = {z0 / Us:.4g} µs"
    raise KeyError(f"unknown measure {measure!r}")


def _sph_arrival_results(entry, base, targets, fem, case) -> list[Result]:
    """The SPH arrival check (design §7): |τ|, the lag of best correlation of the SPH probe's
    pressure with the FEM's over [0, 2z/Us], against limit = "kernel", the kernel support's
    travel time 2h0/Us. A front the correlation does not resolve (peak correlation below the
    entry's min_correlation, or no pressure rise in the window) cannot be evaluated: the gate
    is NOT EVALUATED, which fails like a FAIL."""
    probe = entry["measure"].split(":", 1)[1]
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
            if applies == "sph" and measure.startswith("arrival:"):
                results.extend(_sph_arrival_results(entry, base, targets, fem, case))
                continue
            if not targets:
                results.append(Result(run="—", value=None, limit=entry["limit"],
                                      status="NOT RUN" if "resolution" in entry and sph_all else "NOT EVALUATED",
                                      detail=f"no {applies} run" + (f" at resolution {entry['resolution']} given" if "resolution" in entry else ""), **base))
            for run in targets:
                try:
                    value, detail = _run_measure(measure, run, case)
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
        kind_of, column = measure.split(":", 1)
        if kind_of in ("validation", "verification"):
            results.append(_validation_result(entry, base, sph_all, fem_all, case, tol["convergence"], min_levels))
            continue
        if kind_of == "approach":
            results.append(_approach_result(entry, base, sph_all, fem, column, window))
            continue
        raise KeyError(f"{entry['id']}: unknown measure {measure!r}")
    return results


def _validation_result(entry, base, sph_runs, fem_runs, case, settings, min_levels=None) -> Result:
    """A V&V 20 gate (comparisons/validation.py): `validation:KEY`, the finest SPH against the
    finest FEM, or `verification:KEY`, the finest SPH against the exact value (the plateau
    against ρ0·Us·u), each method's uncertainty from its levels."""
    from .convergence import convergence_of
    from .quantities import CONVERGENCE_QUANTITIES
    from .validation import validate

    kind_of, key = entry["measure"].split(":", 1)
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
    return Result(run=run, value=None if v.E is None else abs(v.E), limit=v.U_val, status=v.verdict,
                  detail=v.detail, **base)


def _approach_result(entry, base, sph_runs, fem, column, window) -> Result:
    """The approach is monotone: the Sprague–Geers C of each SPH level against the finest FEM
    does not grow from one level to the next finer one."""
    if fem is None or len(sph_runs) < 2:
        return Result(run="—", value=None, limit=None, status="NOT EVALUATED",
                      detail="needs a FEM run and two SPH levels", **base)
    from .quantities import spacing_of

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


CONTROL_PREFIX = "control_"


def control_name(row: str) -> str | None:
    """A study row `control_NAME_resK` belongs to the negative control NAME (None: not one)."""
    if not row.startswith(CONTROL_PREFIX):
        return None
    return row[len(CONTROL_PREFIX):].rsplit("_res", 1)[0]


def group_controls(rows):
    """({control: [its SPH runs]}, {control: [why a level has no run]}) of a study's rows
    (comparisons/study_section.py: records); a level whose run failed has no run."""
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


def negative_controls(case, controls: dict, fem_runs, tolerances=None, min_levels=None) -> dict:
    """{control: [Result]}: the validation gates (validation.* and verification.*) of each
    degraded SPH variant's levels against the FEM levels, as the gates judge the SPH. A gate
    that can tell a wrong solution fails at least one of them for every control."""
    tol = tolerances or load_tolerances()
    entries = [e for e in tol["check"] if e["measure"].split(":", 1)[0] in ("validation", "verification")]
    out = {}
    for name, runs in controls.items():
        out[name] = [_validation_result(e, dict(id=e["id"], kind=e["kind"], rationale=e["rationale"]), runs, fem_runs,
                                        case, tol["convergence"], min_levels) for e in entries]
    return out


def controls_caught(results: dict, failed: dict | None = None) -> dict:
    """{control: whether some gate FAILs it, or a level of it failed outright (its run's own
    checks stopped it)}: what a negative control must do."""
    failed = failed or {}
    return {name: any(r.status == "FAIL" for r in rs) or bool(failed.get(name)) for name, rs in results.items()}


def failing_gates(results):
    return [r for r in results if r.fails_check]


def format_table(results) -> str:
    """Markdown table: check, kind, run, value, limit, status, why."""
    rows = ["| check | kind | run | value | limit | result | detail | why this limit |",
            "|---|---|---|---|---|---|---|---|"]
    for r in results:
        value = "—" if r.value is None else f"{r.value:.4g}"
        limit = "—" if r.limit is None else f"{r.limit:.4g}"
        rows.append(f"| {r.id} | {r.kind} | {r.run} | {value} | {limit} | **{r.status}** | {r.detail} | {r.rationale} |")
    return "\n".join(rows)
