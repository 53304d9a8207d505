"""The late flow judged over windows (design §6, "The late flow"), from records only.

The quantities are the history columns of impact/integrals.py, both methods', declared in
tolerances.toml [late_flow] with the windows (20–30, 30–50, 50–75 and 75–90 µs) before the
runs. Each quantity in each window is one number per record: the time mean, the rate (the
change over the window by its length: for `outer.mass_kR` the mean mass flux through r = kR)
or the mean of KE/KE0.

- The r–z SPH levels go through the convergence classifier (comparisons/vv/convergence.py):
  its class and estimate ± U_S.
- The ALE levels give the mesh's U_num the same way, and an ALE ensemble gives U_ens: per
  window, that of the finest mesh with two or more members reaching the window's end (a finer
  ensemble that stops earlier says nothing of the window), 2σ of its members or their range below 5
  (comparisons/analyses/horizon.py: spread_of). U_D = √(U_num² + U_ens²) (V&V 20: the ensemble's
  scatter is a term of the reference's uncertainty, not a reason to drop it).
- The ALE is a reference for a quantity in a window while U_D ≤ U_max·|D|, its levels are
  verified, and its detached mass (eroded elements and islands) stays at or below U_max over
  the window: beyond that share, material the quantity no longer sees could carry more than
  the agreement asked for. Otherwise the window's row says which, and gives the SPH's
  self-convergence alone.
- Where the ALE holds, E = (S − D)/|D| and U_val = √(U_S² + U_D²) go through the V&V 20 rule
  (comparisons/vv/validation.py: validate): PASS only when the whole E ± U_val lies inside U_max.

`horizon_of` gives, per quantity, the start of the first window where the ALE stops being a
reference: the horizon of that comparison, in place of the one t_ref of p8 u_r.

    jetbench analyse late-flow --sph DIR ... --ale DIR ... [--ale-study DIR] [--out DIR]
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np

from ..vv.convergence import convergence
from ..vv.quantities import finite_cell as _cell, reaches, spacing_of, value_at, window_mean
from ..vv.validation import INCONCLUSIVE, validate
from .horizon import spread_of

MEAN, RATE, RATIO_TO_START = "mean", "rate", "ratio_to_start"
NOT_A_REFERENCE = "SPH ONLY"


@dataclasses.dataclass(frozen=True)
class LateQuantity:
    column: str
    statistic: str        # mean | rate | ratio_to_start (the window mean over the first row's value)
    reason: str

    @property
    def name(self) -> str:
        return {MEAN: self.column, RATE: f"d({self.column})/dt",
                RATIO_TO_START: f"{self.column}/{self.column}(0)"}[self.statistic]


def declarations(tolerances) -> tuple[list, list, float]:
    """(windows [(id, start, end, reason)], quantities [LateQuantity], U_max) of [late_flow]."""
    table = tolerances["late_flow"]
    windows = [(w["id"], float(w["start"]), float(w["end"]), w["reason"]) for w in table["window"]]
    quantities = [LateQuantity(c, q["statistic"], q["reason"]) for q in table["quantity"] for c in q["columns"]]
    for q in quantities:
        if q.statistic not in (MEAN, RATE, RATIO_TO_START):
            raise ValueError(f"tolerances.toml [late_flow] quantity {q.column}: statistic {q.statistic!r}; "
                             f"allowed: {MEAN}, {RATE}, {RATIO_TO_START}")
    return windows, quantities, float(table["u_max"])


def window_value(history, quantity: LateQuantity, start: float, end: float) -> float:
    """One record's number for `quantity` over [start, end] (ValueError if the run ends before)."""
    if quantity.statistic == RATE:      # (value_at refuses an end beyond the run)
        return (value_at(history, quantity.column, end) - value_at(history, quantity.column, start)) / (end - start)
    mean = window_mean(history, quantity.column, start, end)
    if quantity.statistic == RATIO_TO_START:
        return mean / float(history[quantity.column].iloc[0])
    return mean


def _reaching(records, end):
    return [r for r in records if reaches(r.history, end)]


def levels_of(records, quantity, start, end, formal_order):
    """The convergence of `quantity` over the records (one spacing each) that reach `end`; None
    below two such levels."""
    here = _reaching(records, end)
    if len(here) < 2:
        return None
    return convergence([spacing_of(r.summary) for r in here], [window_value(r.history, quantity, start, end)
                                                                for r in here], formal_order)


def ensemble_uncertainty(members, quantity, start, end) -> float | None:
    """U_ens: the spread (spread_of) of the members' values (each reaching `end`: ensemble_at);
    None below two."""
    values = [window_value(h, quantity, start, end) for h in members]
    return spread_of(values)[1] if len(values) >= 2 else None


def mesh_reference(levels, meshes, quantity, start, end, u_max, formal_order):
    """(D, U_num, U_ens, why_not): D the ALE's convergence with its uncertainty replaced by U_D
    (None when the ALE is not a reference here), and the reason when it is not. `meshes`:
    [(element size, [member histories])], the ensemble taken from ensemble_at."""
    conv = levels_of(levels, quantity, start, end, formal_order)
    if conv is None:
        return None, None, None, f"fewer than two ALE levels reach {end:g} µs"
    u_ens = ensemble_uncertainty(ensemble_at(meshes, end), quantity, start, end)
    if not conv.verified:
        return None, None, u_ens, f"the ALE levels are not verified ({conv.klass})"
    if u_ens is None:
        return None, conv.uncertainty, None, "no ALE ensemble of two or more members reaches the window's end"
    u_d = math.hypot(conv.uncertainty, u_ens)
    scale = abs(conv.fine)
    if scale == 0.0 or u_d > u_max * scale:
        return None, conv.uncertainty, u_ens, (f"U_D = √(U_num² + U_ens²) = {u_d:.3g} exceeds U_max·|D| = "
                                              f"{u_max * scale:.3g}")
    detached = max(float(np.max(r.history["shape.detached_mass"].to_numpy()[
        (r.history["t"].to_numpy() >= start) & (r.history["t"].to_numpy() <= end)], initial=0.0))
        for r in _reaching(levels, end))
    if detached > u_max:
        return None, conv.uncertainty, u_ens, (f"the ALE's detached mass reaches {detached:.1%} > U_max = "
                                              f"{u_max:.0%} in the window")
    return dataclasses.replace(conv, uncertainty=u_d), conv.uncertainty, u_ens, None


def judge(sph, ale, meshes, quantity, window, u_max, orders) -> dict:
    """One row of the late-flow table: the SPH's class and estimate ± U_S, the ALE's value ± U_D
    while it holds, E ± U_val and the verdict (or the SPH's self-convergence alone)."""
    wid, start, end, _ = window
    row = {"quantity": quantity.name, "window": wid, "start": start, "end": end}
    S = levels_of(sph, quantity, start, end, orders["sph"])
    if S is None:
        return {**row, "verdict": "NOT RUN", "detail": f"fewer than two SPH levels reach {end:g} µs"}
    row.update(sph_class=S.klass, sph_fine=S.fine, sph_estimate=S.estimate, U_S=S.uncertainty)
    D, u_num, u_ens, why_not = mesh_reference(ale, meshes, quantity, start, end, u_max, orders["fem"])
    row.update(U_num=u_num, U_ens=u_ens, ale_why_not=why_not)
    if D is None:
        return {**row, "verdict": NOT_A_REFERENCE if S.verified else INCONCLUSIVE,
                "detail": f"the ALE is not a reference: {why_not}; the SPH's self-convergence alone"}
    v = validate(S, D, u_max)
    return {**row, "ale_fine": D.fine, "U_D": D.uncertainty, "E": v.E, "U_val": v.U_val, "verdict": v.verdict,
            "detail": v.detail}


def judge_all(sph, ale, meshes, tolerances) -> list[dict]:
    """Every declared quantity in every declared window (judge), quantity by quantity."""
    windows, quantities, u_max = declarations(tolerances)
    orders = tolerances["convergence"]["formal_order"]
    return [judge(sph, ale, meshes, q, w, u_max, orders) for q in quantities for w in windows]


def horizon_lines(rows) -> list[str]:
    """Each comparison's horizon in words (horizon_of)."""
    return ["Each comparison's horizon (the first window without a reference): "
            + "; ".join(f"{q}: {'none to the last window' if t is None else f'{t:g} µs'}"
                        for q, t in horizon_of(rows).items()) + "."]


def horizon_of(rows) -> dict:
    """{quantity: the start of its first window where the ALE is not a reference, or None}."""
    out = {}
    for row in sorted(rows, key=lambda r: r["start"]):
        if row["quantity"] not in out:
            out[row["quantity"]] = None
        if out[row["quantity"]] is None and row.get("ale_fine") is None and row["verdict"] != "NOT RUN":
            out[row["quantity"]] = row["start"]
    return out


def table(rows, u_max) -> list[str]:
    lines = [f"| quantity | window | SPH class | SPH estimate ± U_S | ALE ± U_D (U_num, U_ens) | E ± U_val "
             f"(U_max {u_max:.0%}) | verdict |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        ale = (f"not a reference: {r.get('ale_why_not') or '–'}" if r.get("ale_fine") is None else
               f"{_cell(r['ale_fine'])} ± {_cell(r['U_D'])} ({_cell(r['U_num'])}, {_cell(r['U_ens'])})")
        e = "–" if r.get("E") is None else f"{100 * r['E']:+.2f} % ± {_cell(None if r.get('U_val') is None else 100 * r['U_val'], '{:.2f}')} %"
        lines.append(f"| {r['quantity']} | {r['window']} | {r.get('sph_class', '–')} | "
                     f"{_cell(r.get('sph_estimate'))} ± {_cell(r.get('U_S'))} | {ale} | {e} | {r['verdict']} |")
    return lines


def section(sph, ale, horizon, tolerances) -> list[str]:
    """The report's section: the table over every declared quantity and window, the SPH levels
    `sph` against the ALE records `ale`, U_ens from the horizon's ensembles (`horizon`: (t_ref,
    reason, [(element size, member histories)]) of comparisons/analyses/horizon.py, or None)."""
    windows, _, u_max = declarations(tolerances)
    lines = ["## The late flow over windows", ""]
    if len(_reaching(sph, windows[0][2])) < 2:
        return lines + [f"Not run: the table needs two or more SPH levels reaching the first window's end, "
                        f"{windows[0][2]:g} µs, and to {windows[-1][2]:g} µs for every window (`--late-flow`, "
                        "`make late-flow`).", ""]
    rows = judge_all(sph, ale, horizon[2] if horizon else [], tolerances)
    lines += ["The late flow's integrals (impact/integrals.py) over the windows of tolerances.toml [late_flow], "
              "each a mean, a rate (the mass flux through r = kR) or the mean of KE/KE0: the SPH levels' class "
              "and estimate ± U_S; the ALE a reference while its levels are verified, U_D = √(U_num² + U_ens²) ≤ "
              "U_max·|D| and its detached mass ≤ U_max (design §6, \"The late flow\"); else the SPH's "
              "self-convergence alone (SPH ONLY) with the reason.", ""] + table(rows, u_max) + [""]
    return lines + horizon_lines(rows) + [""]


def main(argv=None, prog="python -m comparisons.analyses.late_flow") -> int:
    from impact.contract import RecordError

    from ..vv.checks import load_tolerances
    from ..vv.runs import load_run

    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    ap.add_argument("--sph", action="append", default=[], help="an r–z SPH level (a record to 90 µs)")
    ap.add_argument("--ale", action="append", default=[], help="an ALE level")
    ap.add_argument("--ale-study", action="append", default=[],
                    help="an ALE ensemble study's directory: its members on the finest mesh give U_ens")
    ap.add_argument("--out", help="a directory for tables.md and result.json")
    args = ap.parse_args(argv)
    try:
        tol = load_tolerances()
        u_max = declarations(tol)[2]
        sph = [load_run(d, "sph") for d in args.sph]
        ale = [load_run(d, "fem") for d in args.ale]
        rows = judge_all(sph, ale, ensemble_meshes(args.ale_study, ale), tol)
    except (RecordError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    lines = (["# The late flow over windows (r–z SPH against the ALE while it holds)", ""] + table(rows, u_max)
             + [""] + horizon_lines(rows))
    print("\n".join(lines))
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "tables.md").write_text("\n".join(lines) + "\n")
        (out / "result.json").write_text(json.dumps({"u_max": u_max, "rows": rows, "horizon": horizon_of(rows)},
                                                    indent=1, default=float))
    return 0


def ensemble_meshes(ale_study_dirs, ale) -> list:
    """[(element size, [member histories])] of the ALE ensemble studies (open_question.ale_meshes:
    each mesh's member 0 is the ALE record on it)."""
    from .open_question import ale_meshes

    return list(ale_meshes(ale_study_dirs, ale).items())


def ensemble_at(meshes, end) -> list:
    """The member histories of the finest of `meshes` ([(element size, [histories])]) with two
    or more members reaching `end`; [] when none has."""
    with_spread = [(size, [h for h in hs if reaches(h, end)]) for size, hs in meshes]
    with_spread = [(size, hs) for size, hs in with_spread if len(hs) >= 2]
    return min(with_spread, key=lambda m: m[0])[1] if with_spread else []


if __name__ == "__main__":
    sys.exit(main())
