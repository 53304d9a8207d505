"""The impinging sheet's analytic limits as verification checks (design §6, "The sheet's
analytic limits"), each method's levels against the value the physics gives, from records only.

From about R/u0 until the column above the wall is shorter than R, the flow is a round jet of
radius R impinging on the wall at u0. Three limits follow, each with its allowance derived in
design §6 and computed here from the case:
- `thickness_2R`: the sheet's thickness in the annulus 2R ± R/4, mean over the window, against
  R²/(2r) = R/4 (mass conservation with the sheet at u0); allowance the thin-sheet theory's first
  correction, the sheet's thickness times its free surface's curvature, h·h'' = R⁴/(2r⁴) = 1/32;
- `speed_2R`: the mass-weighted speed in that annulus against u0 (Bernoulli along the free
  surface, p = 0 at both ends); the same allowance (the pressure of the streamlines' curvature,
  ρu0²·h·h'', over ρu0²);
- `front_acceleration`: the change of the front's speed, dr_f/dt over the window's second half
  minus over its first, over u0, against 0 (at p = 0 the front is ballistic); allowance the
  viscous deceleration over the window, 2μ·Δt/(ρr²) at r = 2R, of order 1e-6.

The 2R checks hold only for sheet material the quasi-steady jet fed. `quasi_steady_window`
derives when that material is in the annulus, from the case and the two premises declared in
tolerances.toml [sheet_limits]: the turning flow is set up after `steady_after` R/u0 (the jet
has moved R into the region of size R), and the jet stays semi-infinite while the column above
the wall is at least `column_at_least` R long (the top's disturbance of the potential flow
decays as exp(−2.405·L/R), 0.8 % at L = 2R, below the thin-sheet allowance). The material leaves
the turning region, about R from the axis, and reaches 2R a travel time R/u0 later. A case whose
column is too short for such a window gets "premise not met: cannot decide". The front's window
is declared (30–75 µs: in the thin sheet at p = 0).

A family's levels reaching the window's end go through the convergence classifier; the V&V 20
rule then takes the analytic value with its allowance as the reference's uncertainty: PASS only
when E ± U_val lies inside U_max. A sheet thinner than `resolved_spacings` spacings of the
finest level (h < 3Δ) is under-resolved there: the check says so and does not decide. The
smallest deviation each check would fail is printed beside it (U_max + U_val: a FAIL needs
|E| − U_val > U_max).

    jetbench analyse sheet-limits --case CASE --family NAME=DIR[,DIR...] ... [--out DIR]
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from ..vv.convergence import Convergence, convergence
from ..vv.quantities import reaches, spacing_of, value_at, window_mean
from ..vv.validation import INCONCLUSIVE, validate

CHECKS = ("thickness_2R", "speed_2R", "front_acceleration")
SHEET_AT = 2.0          # the annulus 2R (impact/integrals.py: SHEET_FROM)


def analytic(check: str, case, span: float = 0.0) -> tuple[float, float, float]:
    """(exact value, allowance relative to `scale`, scale) of a check for the case (module
    docstring); `span` is the window's length (µs), which the front's viscous allowance needs."""
    radius, u0 = case.radius, case.velocity
    r = SHEET_AT * radius
    thin_sheet = radius ** 4 / (2 * r ** 4)                 # h·h'' with h = R²/(2r): R⁴/(2r⁴)
    if check == "thickness_2R":
        return radius ** 2 / (2 * r), thin_sheet, radius ** 2 / (2 * r)
    if check == "speed_2R":
        return u0, thin_sheet, u0
    if check == "front_acceleration":
        # The extensional viscous force 2μu0/r² per volume over the window: Δv/u0 = 2μ·span/(ρr²),
        # at r = 2R (the front is further out: a bound).
        return 0.0, 2 * case["material.viscosity"] * span / (case.rho0 * r ** 2), u0
    raise ValueError(f"sheet check {check!r}; allowed: {', '.join(CHECKS)}")


def quasi_steady_window(case, steady_after: float, column_at_least: float):
    """(start, end) in µs of the time when the annulus at 2R holds sheet material that the
    quasi-steady jet fed (module docstring), or None when the column is too short for any."""
    radius, u0 = case.radius, case.velocity
    travel = (SHEET_AT - 1.0) * radius / u0              # from the turning region (r ≈ R) to 2R
    first_exit = steady_after * radius / u0
    last_exit = (case.height - column_at_least * radius) / u0
    if last_exit <= first_exit:
        return None
    return first_exit + travel, last_exit + travel


def record_value(history, check: str, start: float, end: float) -> float:
    """One record's number for a check over [start, end] (ValueError if the run ends before)."""
    if check == "thickness_2R":
        return window_mean(history, "sheet.thickness_2R", start, end)
    if check == "speed_2R":
        return window_mean(history, "sheet.speed_2R", start, end)
    mid = 0.5 * (start + end)
    r0, rm, r1 = (value_at(history, "shape.front_radius", t) for t in (start, mid, end))
    return (r1 - rm) / (end - mid) - (rm - r0) / (mid - start)


def judge(records, check, window, case, u_max, formal_order, resolved_spacings) -> dict:
    """One family's verdict on one check (module docstring)."""
    start, end = window
    exact, allowance, scale = analytic(check, case, end - start)
    row = {"check": check, "window": f"{start:g}–{end:g} µs", "exact": exact, "allowance": allowance}
    here = [r for r in records if reaches(r.history, end)]
    if not here:
        return {**row, "verdict": "NOT RUN", "detail": f"no level reaches {end:g} µs"}
    spacings = [spacing_of(r.summary) for r in here]
    values = [record_value(r.history, check, start, end) for r in here]
    row.update(levels=len(here), finest_spacing=min(spacings), fine_value=values[spacings.index(min(spacings))])
    if check != "front_acceleration":
        thickness = case.radius ** 2 / (2 * SHEET_AT * case.radius)
        if thickness < resolved_spacings * min(spacings):
            return {**row, "verdict": INCONCLUSIVE,
                    "detail": f"under-resolved at 2R: the sheet's h = {thickness:.3g} cm < {resolved_spacings:g}Δ = "
                              f"{resolved_spacings * min(spacings):.3g} cm on the finest level; cannot decide"}
    if len(here) < 2:
        return {**row, "verdict": INCONCLUSIVE,
                "detail": f"one level: E = {(values[0] - exact) / scale:+.3g} with no U_num; cannot decide"}
    S = convergence(spacings, values, formal_order)
    # The analytic value as the reference, its allowance the reference's uncertainty.
    D = Convergence([0.0], [exact], "analytic", None, None, None, None, exact, allowance * scale,
                    "the impinging sheet's limit (design §6)")
    v = validate(S, D, u_max, relative_to=scale)
    power = None if v.U_val is None else u_max + v.U_val
    # validate's words name its two sides SPH and FEM: here they are this family and the limit.
    family = "SPH" if records[0].method == "sph" else "the mesh"
    detail = v.detail.replace("SPH ", f"{family} ", 1).replace("against FEM", "against the limit", 1)
    return {**row, "class": S.klass, "estimate": S.estimate, "E": v.E, "U_val": v.U_val, "verdict": v.verdict,
            "fails_beyond": power, "detail": detail}


def main(argv=None, prog="python -m comparisons.analyses.sheet_limits") -> int:
    from impact.case import CaseError, load_case
    from impact.contract import RecordError

    from ..vv.checks import load_tolerances
    from ..vv.runs import load_run

    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    ap.add_argument("--case", required=True)
    ap.add_argument("--family", action="append", default=[], metavar="NAME=DIR[,DIR...]",
                    help="one method's levels, e.g. 'r–z SPH=runs/rz/sph_res4,runs/rz/sph_res8'")
    ap.add_argument("--out", help="a directory for tables.md and result.json")
    args = ap.parse_args(argv)
    try:
        case = load_case(args.case)
        tol = load_tolerances()
        table = tol["sheet_limits"]
        families = []
        for spec in args.family:
            name, _, dirs = spec.partition("=")
            if not name or not dirs:
                raise ValueError(f"--family {spec!r}: allowed: NAME=DIR[,DIR...]")
            families.append((name, [load_run(d) for d in dirs.split(",")]))
        rows = []
        steady = quasi_steady_window(case, float(table["steady_after"]), float(table["column_at_least"]))
        for name, records in families:
            method = records[0].method
            for check in table["check"]:
                window = (steady if check.get("window") == "quasi_steady"
                          else (float(check["start"]), float(check["end"])))
                if window is None:
                    rows.append({"family": name, "check": check["id"], "window": "none", "exact": math.nan,
                                 "allowance": math.nan, "verdict": INCONCLUSIVE,
                                 "detail": f"premise not met: the column (H = {case.height / case.radius:.3g} R) is too "
                                           f"short for sheet material fed by a quasi-steady jet at 2R; cannot decide"})
                    continue
                row = judge(records, check["id"], window, case,
                            float(table["u_max"]), float(tol["convergence"]["formal_order"][method]),
                            float(table["resolved_spacings"]))
                rows.append({"family": name, **row})
    except (CaseError, RecordError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    lines = ["# The impinging sheet's analytic limits", "",
             f"| family | check | window | exact ± allowance | levels | E ± U_val (U_max {table['u_max']:.0%}) | "
             "fails beyond | verdict |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        e = "–" if r.get("E") is None else f"{100 * r['E']:+.2f} % ± {100 * (r.get('U_val') or math.nan):.2f} %"
        power = "–" if r.get("fails_beyond") is None else f"{100 * r['fails_beyond']:.1f} %"
        lines.append(f"| {r['family']} | {r['check']} | {r['window']} | {r['exact']:.4g} ± {100 * r['allowance']:.2g} % "
                     f"| {r.get('levels', 0)} | {e} | {power} | {r['verdict']}: {r['detail']} |")
    print("\n".join(lines))
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "tables.md").write_text("\n".join(lines) + "\n")
        (out / "result.json").write_text(json.dumps({"rows": rows}, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
