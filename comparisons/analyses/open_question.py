"""The open question's verdict (design §6, "The open question: disorder and its power"): the
physical criterion for each inversion, the sheet phase's collapse, the rule declared before the
runs, and its command, over the disorder measure of comparisons/analyses/disorder.py.

    jetbench analyse open-question --sph-study runs/study_disorder [--sph DIR ...] --ale DIR ...
        [--ale-study runs/study_ale_ensemble ...] [--beside NAME=DIR,...] [--noise-power] --out reports/tangling

It writes OUT/tables.md and OUT/result.json (with the horizon `t_ref`), which `make report` reads.
It also holds the readers of study directories that the late-flow and erosion analyses share.
"""
from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import numpy as np

from impact.reading import read_history

from .disorder import (SAMPLE_DT, FamilyDisorder, alternating_tangling, correlated_noise, declarations,
                       family_disorder, group_levels, judged_sets, line_radii0, lines_of, neighbour_differences,
                       paper_amplitude, power_of, record_disorder, velocity_scale)
from ..vv.quantities import finite_cell
from .tangling import crossings_beyond


def study_members(study: Path, partial: dict | None = None) -> tuple[dict, dict]:
    """{family: [history of each complete member]} and {family: members not complete}; the
    histories of members that ended early go to `partial` ({family: [history]}) when given."""
    families, missing = {}, {}
    for name, row in study_rows(study):
        if row["status"] != "complete" or not row["record"]:
            missing.setdefault(name, []).append(f"member {row['member']}: {row['status']}"
                                                + (f" at {float(row['t_reached_us']):.3g} µs" if row.get("t_reached_us") else ""))
            if partial is not None and row["record"] and (study / row["record"] / "history.csv").exists():
                partial.setdefault(name, []).append(read_history(study / row["record"]))
            continue
        families.setdefault(name, []).append(read_history(study / row["record"]))
    return families, missing


def study_rows(study: Path):
    """(family, row) of each row of a study's study.csv, the family named as the readers here
    name it: a row's name or the factorial's (_factorial_family), ale_<size>cm for the mesh."""
    with open(study / "study.csv", newline="") as f:
        for row in csv.DictReader(f):
            yield ((row["row"] or _factorial_family(row)) if row["solver"] == "sph"
                   else f"ale_{row['fem.element_size'].replace(' ', '')}"), row


def _factorial_family(row) -> str:
    """A factorial run's family name: an r–z level (studies/disorder.toml's judged family) as
    rz_default_res<k>; a 3D one by its layout."""
    k = row.get("sph.resolution") or "1"
    if row.get("sph.geometry") == "axisymmetric":
        return f"rz_default_res{k}"
    return f"{'lattice3d' if row.get('sph.layout') == 'lattice' else 'paper3d'}_res{k}"


def ale_meshes(ensemble_dirs, ale_records=(), pairs=()) -> dict:
    """{element size: [member histories]} of ALE ensemble studies, each mesh's member 0 the
    ALE record on it (the case itself), and a record's mesh without an ensemble one member
    (its mean in the mesh sequence, no spread). `ale_records`: loaded runs (comparisons/vv/runs.py);
    `pairs`: (history, summary) records, members and levels alike."""
    from ..vv.quantities import spacing_of

    meshes = {}
    for d in ensemble_dirs:
        families, _ = study_members(Path(d))
        for name, histories in families.items():
            meshes.setdefault(float(name[len("ale_"):-len("cm")]), []).extend(histories)
    for history, summary in [(run.history, run.summary) for run in ale_records] + list(pairs):
        meshes.setdefault(spacing_of(summary), []).append(history)
    return meshes


# ---- The physical criterion and the sheet's collapse -----------------------------------------

def radii_of(history, summary, line_set, t):
    """r(t) of each line on `t`: its initial radius (the probe's particle's, for `particles`; the
    layer's own) plus its recorded radial displacement."""
    t_lines, U = lines_of(history, summary, line_set, "ur")
    return line_radii0(summary, line_set)[:, None] + np.array([np.interp(t, t_lines, u) for u in U])


def inversions(t, V, band):
    """[(pair i, start time)]: each time a neighbouring pair goes into inversion (v_i above v_{i+1}
    by more than its band, having been ordered by more than it: crossings_beyond's trigger)."""
    out = []
    for i in range(V.shape[0] - 1):
        for tc in crossings_beyond(t, V[i + 1], V[i], band[i]):
            k = int(np.searchsorted(t, tc))
            after = slice(k, min(k + 5, len(t)))
            if np.mean(V[i, after] - V[i + 1, after]) > 0.0:
                out.append((i, float(tc)))
    return out


def thickening(V, R, i, k0, k1) -> bool:
    """Whether the flow between lines i and i+1 compresses radially and thickens over samples
    [k0, k1): ∂u_r/∂r < 0 and ∂u_r/∂r + ū_r/r̄ < 0 (the sheet's thickness rate, incompressible:
    ḣ/h = −(∂u_r/∂r + u_r/r)), by their mean."""
    dr = R[i + 1, k0:k1] - R[i, k0:k1]
    if dr.size == 0 or np.any(dr <= 0.0):
        return False
    dudr = (V[i + 1, k0:k1] - V[i, k0:k1]) / dr
    hoop = 0.5 * (V[i, k0:k1] + V[i + 1, k0:k1]) / (0.5 * (R[i, k0:k1] + R[i + 1, k0:k1]))
    return bool(np.mean(dudr) < 0.0 and np.mean(dudr + hoop) < 0.0)


def physical_criterion(level, finer, line_set, window, decl) -> dict:
    """design §6: for each inversion of a neighbouring pair that starts in `window` on the record
    `level` ((history, summary)), whether the flow between the two compressed radially and
    thickened over the smoothing time after it, and whether the same pair inverts and thickens
    within one smoothing time of it on the next finer record `finer` (None: not testable).
    An inversion with neither is numerical."""
    width = float(decl["smoothing"])
    counts = {"inversions": 0, "thickening": 0, "persists": 0, "numerical": 0, "testable": finer is not None}
    _, start, end = window
    h, s = level
    t, V = lines_of(h, s, line_set)
    R = radii_of(h, s, line_set, t)
    n = max(1, int(round(width / SAMPLE_DT)))
    sigma = np.sqrt(np.mean(neighbour_differences(V, decl)[2] ** 2, axis=1))
    band = float(decl["band_sigmas"]) * sigma
    if finer is not None:
        tf, Vf = lines_of(finer[0], finer[1], line_set)
        Rf = radii_of(finer[0], finer[1], line_set, tf)
    for i, tc in inversions(t, V, band):
        if not start <= tc <= end:
            continue
        counts["inversions"] += 1
        k0 = int(np.searchsorted(t, tc))
        thick = thickening(V, R, i, k0, k0 + n)
        persists = False
        if finer is not None:
            a, b = int(np.searchsorted(tf, tc - width)), int(np.searchsorted(tf, tc + width))
            inverted = np.flatnonzero(Vf[i, a:b] > Vf[i + 1, a:b])
            persists = bool(inverted.size) and thickening(Vf, Rf, i, a + int(inverted[0]), a + int(inverted[0]) + n)
        counts["thickening"] += thick
        counts["persists"] += persists
        counts["numerical"] += not thick and not persists
    return counts


def sheet_collapse(history, summary, line_set, window, max_shift=20.0) -> float | None:
    """The residual of u_i(t) ≈ F(t − t_i) over `window` (the sheet phase: every bottom particle on
    one curve shifted in time): each off-axis line against the next one out, at the shift in
    [−max_shift, max_shift] µs that fits it best, the largest rms residual over u0. None where
    the record does not cover the window."""
    t, V = lines_of(history, summary, line_set)
    u0 = velocity_scale(summary)
    keep = (t >= window[1]) & (t <= window[2])
    if keep.sum() < 10:
        return None
    worst = 0.0
    for line, ref in zip(V[1:-1], V[2:]):
        best = math.inf
        for shift in np.arange(-max_shift, max_shift + 1e-9, 0.1):
            moved = np.interp(t[keep] - shift, t, ref, left=np.nan, right=np.nan)
            ok = ~np.isnan(moved)
            if ok.sum() >= 0.5 * keep.sum():
                best = min(best, float(np.sqrt(np.mean((line[keep][ok] - moved[ok]) ** 2))))
        worst = max(worst, best)
    return worst / u0


# ---- The verdict --------------------------------------------------------------------------
# The rule, declared with tolerances.toml [open_question] before the runs it reads
# (studies/disorder.toml, studies/disorder_ale.toml). Per window and line set, from the SPH
# family S (its finest level's X̄ ± U_S), the mesh reference R while the window ends by the
# horizon t_ref (X̄ ± U_R, the ALE levels and their ensemble), the power P (power_of, the
# alternating tangling) and Fig. 7's size A (paper_amplitude). The question is whether the
# tangling is in the flow or an SPH error, so the mesh, an independent method, is asked first:
# - with R:
#   - R shows none (X_R − U_R ≤ 0): **numerical** where a tangling of Fig. 7's size would show on
#     it (P_R ≤ A): the tangling the paper saw is not in the flow, whatever the SPH's U;
#   - R shows disorder (X_R − U_R > 0): the flow has it. By V&V 20, E = X_S − X_R and
#     U_val = √(U_S² + U_R²) against U_max (in u0): **physical** where the SPH adds less than
#     U_max over the whole interval (E + U_val ≤ U_max; an SPH that shows less than the flow
#     damps the tangling, it does not make it); **numerical** where it adds more (E − U_val > U_max);
#   - each decision stands only if its negative control fails it (`controls`): Fig. 7's tangling
#     put into the SPH's records must not be found physical, and put into the mesh's records it
#     must not be found numerical;
# - without R (after the horizon), from the SPH family alone (three levels or more, verified):
#   - **physical**: S shows disorder at a verified estimate (X − U > 0) and none of its inversions
#     on the second finest level is numerical (physical_criterion);
#   - **numerical**: S shows none though Fig. 7's size would show (P_S ≤ A), or an inversion is
#     numerical (neither thickening nor persisting on the finer level);
# - **undecided** otherwise, with the reason: a missing term of U, unverified levels, a power
#   above Fig. 7's size, or a control that did not fail. Never counted as a decision.
# (Until 2026-12-25 the branch with R asked for two-sided agreement, |E| + U_val ≤ U_max, before
# the mesh's own finding, and the SPH's U before either; design §6 says what that rule gave.)
PHYSICAL, NUMERICAL, UNDECIDED = "physical", "numerical", "undecided"


def verdict(S: FamilyDisorder, R: FamilyDisorder | None, power_S, power_R, paper, criterion, u_max):
    """(verdict, [reasons]) of one window and line set by the rule above (its controls apart:
    `controls`)."""
    if S.X is None:
        return UNDECIDED, [f"the SPH family does not cover the window ({S.note})"]
    if R is not None:
        if R.X is None or R.U is None:
            return UNDECIDED, [f"the mesh reference has no U here ({R.note})"]
        mesh = f"mesh X̄ = {R.X:.4g} ± {R.U:.2g} u0"
        if not R.X - R.U > 0.0:
            if power_R is not None and power_R <= paper:
                return NUMERICAL, [mesh, f"the mesh shows no disorder beyond its U, and a tangling of Fig. 7's size "
                                         f"({paper:.3g} u0) would show on it (power {power_R:.3g} u0): the paper's "
                                         "tangling is not in the flow"]
            return UNDECIDED, [mesh, "the mesh shows none, but its power is above Fig. 7's size"]
        if S.U is None:
            return UNDECIDED, [mesh, f"the mesh shows disorder, but the SPH's U is not known ({S.note}): whether it "
                                     "adds disorder of its own cannot be told"]
        E, U_val = S.X - R.X, math.hypot(S.U, R.U)
        head = f"SPH X̄ = {S.X:.4g} ± {S.U:.2g} u0, {mesh}: E = {E:+.4g} ± {U_val:.2g} u0 against U_max = {u_max:g} u0"
        if E + U_val <= u_max:
            return PHYSICAL, [head, "the mesh shows the disorder, and the SPH adds less than U_max to it over the "
                                    "whole interval"]
        if E - U_val > u_max:
            return NUMERICAL, [head, "the SPH's disorder exceeds the flow's by more than U_max over the whole interval"]
        return UNDECIDED, [head, "the interval crosses U_max"]
    if S.U is None:
        return UNDECIDED, [f"the SPH's U is not known: {S.note}"]
    head = f"after the horizon: SPH X̄ = {S.X:.4g} ± {S.U:.2g} u0 ({S.klass or 'one level'})"
    if S.klass is None or S.U_num is None or len(S.levels) < 3:
        return UNDECIDED, [head, "the SPH alone decides only on three verified levels or more"]
    numerical_inversions = criterion is not None and criterion["testable"] and criterion["numerical"] > 0
    if numerical_inversions:
        return NUMERICAL, [head, f"{criterion['numerical']} of {criterion['inversions']} inversions neither thicken "
                                 "nor persist on the finer level"]
    if S.detected and criterion is not None and criterion["testable"]:
        return PHYSICAL, [head, "the disorder is beyond its U at a verified estimate, and every inversion thickens "
                                "or persists on the finer level"]
    if not S.detected and power_S is not None and power_S <= paper:
        return NUMERICAL, [head, f"no disorder beyond U, and a tangling of Fig. 7's size ({paper:.3g} u0) would show "
                                 f"(power {power_S:.3g} u0): the paper's tangling is not in the flow"]
    return UNDECIDED, [head, "power above Fig. 7's size" if power_S is None or power_S > paper
                       else "the physical criterion cannot be tested"]


def controls(decision, S, R, S_tangled, R_tangled, power_S, power_R, paper, criterion, u_max) -> dict:
    """The negative control of a decision with the mesh (the rule above): the verdict again with
    Fig. 7's tangling put into the SPH's records (`S_tangled`), which a physical verdict's
    control must not find physical, and into the mesh's (`R_tangled`), which a numerical one's
    must not find numerical. {control's verdict, whether it failed the decision, and what it
    was}; None without a decision with the mesh."""
    if R is None or decision not in (PHYSICAL, NUMERICAL):
        return None
    if decision == PHYSICAL:
        v = verdict(S_tangled, R, power_S, power_R, paper, criterion, u_max)[0]
        return {"control": "Fig. 7's tangling put into the SPH's records", "verdict": v, "failed": v != PHYSICAL}
    v = verdict(S, R_tangled, power_S, power_R, paper, criterion, u_max)[0]
    return {"control": "Fig. 7's tangling put into the mesh's records", "verdict": v, "failed": v != NUMERICAL}


# ---- The analysis over families, and its command ----------------------------------------------

def tangled(records, line_set, decl, formal_order, amplitude) -> list:
    """[FamilyDisorder] of the records with Fig. 7's tangling (alternating, at its rate, phase 0)
    of `amplitude` u0 put in: the negative controls' families."""
    inject = alternating_tangling(amplitude, float(decl["paper_rate"]), 0.0)
    per_record = [record_disorder(h, s, line_set, decl, inject) for h, s in records]
    return family_disorder(records, line_set, decl, formal_order, per_record)


def judge_windows(sph, ale, t_ref, decl, orders, others=()) -> list[dict]:
    """Per window, per line set (judged_sets): the SPH family's and the mesh's disorder, the
    power on each, Fig. 7's size, the physical criterion on the SPH's second finest level
    against its finest, the sheet's collapse residual, the verdict (the rule above) and its
    negative control. `sph`, `ale`: (history, summary) records; `others`: [(name, records)]
    shown beside, without a verdict."""
    u_max = float(decl["u_max"])
    sph_levels = group_levels(sph)
    finest = [sph[k[0]] for k in sph_levels.values()]
    level, finer = (finest[-2], finest[-1]) if len(finest) >= 2 else (finest[-1], None)
    tangling = lambda rate: (lambda a, k: alternating_tangling(a, rate, 2.0 * math.pi * k / int(decl["power_trials"])))
    sets = judged_sets([s for _, s in sph] + [s for _, s in ale])
    out = []
    tables = {ls: family_disorder(sph, ls, decl, orders["sph"]) for ls in sets}
    ale_tables = {ls: family_disorder(ale, ls, decl, orders["fem"]) for ls in sets} if ale else {}
    powers = {ls: power_of(sph, ls, decl, tangling(float(decl["paper_rate"])), orders["sph"], tables[ls])
              for ls in sets}
    ale_powers = ({ls: power_of(ale, ls, decl, tangling(float(decl["paper_rate"])), orders["fem"], ale_tables[ls])
                   for ls in sets} if ale else {})
    beside = {name: {ls: family_disorder(recs, ls, decl, orders["sph"])
                     for ls in sets if ls in judged_sets([s for _, s in recs])} for name, recs in others}
    for w, window in enumerate(decl["windows"]):
        wid, start, end = window
        within = ale and t_ref is not None and end <= t_ref
        rows = {}
        for ls in sets:
            S = tables[ls][w]
            R = ale_tables[ls][w] if within else None
            paper = paper_amplitude(sph, ls, window)
            criterion = physical_criterion(level, finer, ls, window, decl) if S.X is not None else None
            power_R = ale_powers[ls][w] if within else None
            v, reasons = verdict(S, R, powers[ls][w], power_R, paper, criterion, u_max)
            control = None
            if within and v in (PHYSICAL, NUMERICAL):
                S_t = tangled(sph, ls, decl, orders["sph"], paper)[w] if v == PHYSICAL else None
                R_t = tangled(ale, ls, decl, orders["fem"], paper)[w] if v == NUMERICAL else None
                control = controls(v, S, R, S_t, R_t, powers[ls][w], power_R, paper, criterion, u_max)
                if not control["failed"]:
                    reasons = reasons + [f"but its negative control ({control['control']}) was found {control['verdict']} "
                                         "too, so the decision does not stand"]
                    v = UNDECIDED
            rows[ls] = {"sph": dataclasses.asdict(S), "ale": None if R is None else dataclasses.asdict(R),
                        "power_sph": powers[ls][w], "power_ale": power_R,
                        "paper_amplitude": paper, "criterion": criterion,
                        "collapse": sheet_collapse(*(finer or level), ls, window),
                        "beside": {name: dataclasses.asdict(t[ls][w]) for name, t in beside.items() if ls in t},
                        "verdict": v, "reasons": reasons, "control": control}
        out.append({"window": wid, "start": start, "end": end, "within_horizon": bool(within), "line_sets": rows})
    return out


def noise_power(records, decl, formal_order, line_set="particles") -> dict:
    """{time scale: [per window, the smallest correlated-noise amplitude the rule takes for
    disorder in detect_fraction of the trials, or None]} (power_of with correlated_noise)."""
    clean = family_disorder(records, line_set, decl, formal_order)
    return {tau: power_of(records, line_set, decl, lambda a, k, tau=tau: correlated_noise(a, tau, 1000 + k),
                          formal_order, clean) for tau in decl["noise_times"]}


def _fmt(x, f="{:.3g}"):
    return finite_cell(x, f)


def _control_cell(control) -> str:
    if control is None:
        return "–"
    return f"{control['verdict']} ({'failed it' if control['failed'] else 'did not fail it'})"


def tables(result) -> list[str]:
    """The verdict table: per window and line set."""
    lines = [f"The mesh's horizon t_ref = {_fmt(result['t_ref'])} µs; U_max = {result['u_max']:g} u0. Disorder in "
             "units of u0: D̄ the mean of D(t), X̄ = D̄ − the noise floor ± U (time, levels, ensemble); P the power "
             "(the smallest alternating tangling told apart in 80 % of trials), A Fig. 7's size; the control: the verdict "
             "with Fig. 7's tangling put into the SPH's records (for a physical verdict) or the mesh's (for a numerical "
             "one), which must differ for the decision to stand. `layer`: the whole bottom layer of each record.", "",
             "| window | lines | SPH D̄ / X̄ ± U (class) | crossings | mesh X̄ ± U | P (SPH, mesh) | A | inversions: "
             "thickening, persisting, numerical | collapse residual | control | verdict |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for w in result["windows"]:
        for ls, r in w["line_sets"].items():
            S, R, c = r["sph"], r["ale"], r["criterion"] or {}
            lines.append(
                f"| {w['window']} µs | {ls} | {_fmt(S['D'])} / {_fmt(S['X'])} ± {_fmt(S['U'])} ({S['klass'] or 'one level'}) "
                f"| {_fmt(S['crossings'], '{}')} | {'after the horizon' if R is None else f'{_fmt(R[chr(88)])} ± {_fmt(R[chr(85)])}'} "
                f"| {_fmt(r['power_sph'])}, {_fmt(r['power_ale'])} | {_fmt(r['paper_amplitude'])} "
                f"| {c.get('inversions', '–')}: {c.get('thickening', '–')}, {c.get('persists', '–') if c.get('testable') else 'untested'}, "
                f"{c.get('numerical', '–')} | {_fmt(r['collapse'])} | {_control_cell(r.get('control'))} "
                f"| **{r['verdict']}**: {'; '.join(r['reasons'])} |")
    for ls in ("particles", "layer") if result.get("beside") else ():
        if ls not in result["windows"][0]["line_sets"]:
            continue
        lines += ["", f"Beside (no verdict): each family's D̄ / X̄ ± U (crossings) per window, {ls} lines; – where "
                  "the family does not cover half the window.", "",
                  "| family | " + " | ".join(w["window"] + " µs" for w in result["windows"]) + " |",
                  "|---|" + "---|" * len(result["windows"])]
        for name in result["beside"]:
            if name not in result["windows"][0]["line_sets"][ls]["beside"]:
                continue
            cells = [w["line_sets"][ls]["beside"][name] for w in result["windows"]]
            lines.append(f"| {name} | " + " | ".join(
                "–" if c["X"] is None else f"{_fmt(c['D'])} / {_fmt(c['X'])} ± {_fmt(c['U'])} ({_fmt(c['crossings'], '{}')})"
                for c in cells) + " |")
    if result.get("noise_power"):
        lines += ["", "Correlated noise (Ornstein–Uhlenbeck) the rule takes for disorder in 80 % of trials, smallest "
                  "amplitude in u0 (particle lines of the SPH family; – none of the amplitudes tried):", "",
                  "| time scale | " + " | ".join(w["window"] + " µs" for w in result["windows"]) + " |",
                  "|---|" + "---|" * len(result["windows"])]
        for tau, p in result["noise_power"].items():
            lines.append(f"| {tau} µs | " + " | ".join(_fmt(x) for x in p) + " |")
    return lines


def _records(dirs):
    from impact.reading import read_history, read_summary

    return [(read_history(d), read_summary(d)) for d in dirs]


def study_records(study) -> dict:
    """{family: [(history, summary)]} of a study's complete members (open_question.py's family
    names: rz_default_res<k>, a row's name, ale_<size>cm)."""
    out = {}
    for name, row in study_rows(study):
        if row["status"] == "complete" and row["record"]:
            out.setdefault(name, []).extend(_records([study / row["record"]]))
    return out


def main(argv=None, prog="python -m comparisons.analyses.open_question") -> int:
    """The open question's verdict over the declared windows: `--sph` the judged SPH family's
    records (levels and members), `--ale` the ALE levels, `--ale-study` their ensembles (the
    horizon t_ref and U_ens), `--beside NAME=DIR,...` families shown without a verdict."""
    import argparse
    import json
    import sys
    from pathlib import Path

    from impact.contract import RecordError

    from ..report.markdown import write_page
    from ..vv.checks import load_tolerances
    from .horizon import reference_horizon

    ap = argparse.ArgumentParser(prog=prog, description=main.__doc__.split(":")[0])
    ap.add_argument("--sph", action="append", default=[], help="a record of the judged SPH family")
    ap.add_argument("--sph-study", action="append", default=[], help="a study whose complete SPH members join --sph")
    ap.add_argument("--ale", action="append", default=[], help="an ALE level")
    ap.add_argument("--ale-study", action="append", default=[], help="an ALE ensemble study")
    ap.add_argument("--beside", action="append", default=[], metavar="NAME=DIR[,DIR...]")
    ap.add_argument("--noise-power", action="store_true", help="also measure the correlated noise's power")
    ap.add_argument("--out", help="a directory for tables.md and result.json")
    args = ap.parse_args(argv)
    try:
        tol = load_tolerances()
        decl = declarations(tol)
        orders = tol["convergence"]["formal_order"]
        sph = _records(args.sph)
        beside = []
        for d in args.sph_study:
            for name, recs in study_records(Path(d)).items():
                (sph.extend(recs) if name.startswith("rz_default") else beside.append((name, recs)))
        for spec in args.beside:
            name, _, dirs = spec.partition("=")
            if not name or not dirs:
                raise ValueError(f"--beside {spec!r}: allowed: NAME=DIR[,DIR...]")
            beside.append((name, _records(dirs.split(","))))
        if not sph:
            raise ValueError("no SPH record given (--sph, --sph-study)")
        ale = _records(args.ale)
        for d in args.ale_study:
            for recs in study_records(Path(d)).values():
                ale.extend(recs)
        t_ref = reference_horizon(list(ale_meshes((), pairs=ale).items()))[0] if ale else None
        result = {"t_ref": t_ref, "u_max": float(decl["u_max"]),
                  "windows": judge_windows(sph, ale, t_ref, decl, orders, beside),
                  "beside": [name for name, _ in beside]}
        if args.noise_power:
            result["noise_power"] = {str(k): v for k, v in noise_power(sph, decl, orders["sph"]).items()}
    except (RecordError, ValueError, OSError, KeyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    lines = ["# The paper's open question: disorder of the v_r lines, its power and the verdict", ""] + tables(result)
    print("\n".join(lines))
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "tables.md").write_text("\n".join(lines) + "\n")
        (out / "result.json").write_text(json.dumps(result, indent=1, default=float))
        write_page(out, lines[2:], "The open question: does the tangling exist?")
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
