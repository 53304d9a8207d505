"""The report's "Curves" section (design §6 "Curves"): the probe × window verdicts of one SPH
family against the mesh reference (comparisons/vv/curves.py), as a matrix figure and a table, with
the findings beside them: each level's Sprague–Geers M and P per window, the edge particle's
speed against ln(1/Δ), and what each method's levels cost to meet the curves within 5 % and 1 %.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..vv import curves
from .figures import _save
from ..vv.quantities import spacing_of
from ..vv.validation import FAIL, INCONCLUSIVE, PASS

COLOURS = {PASS: "#4c9f50", INCONCLUSIVE: "#f2c14e", FAIL: "#d1495b", curves.NOT_EVALUATED: "#c8c8c8",
           curves.NOT_RUN: "#ececec"}
TOLERANCES = (0.05, 0.01)


def counts_line(results) -> str:
    """"9 PASS · 0 FAIL · 3 INCONCLUSIVE · …" of a set of results (every verdict named)."""
    n = curves.counts(results)
    return " · ".join(f"{n.get(v, 0)} {v}" for v in curves.VERDICT_ORDER)


def matrix_figure(results, windows, title, out: Path):
    """The verdicts as a grid, one row per quantity and one column per window, coloured by
    verdict, each cell E ± U_val (%)."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    rows = []
    for r in results:
        label = r.id[len("curve."):].split("@")[0]
        if label not in rows:
            rows.append(label)
    by = {(r.id[len("curve."):].split("@")[0], r.id.split("@")[1]): r for r in results}
    fig, ax = plt.subplots(figsize=(2.0 + 1.9 * len(windows), 1.2 + 0.24 * len(rows)))
    for i, label in enumerate(rows):
        for j, w in enumerate(windows):
            r = by.get((label, w.id))
            if r is None:
                continue
            ax.add_patch(plt.Rectangle((j, i), 1, 1, color=COLOURS.get(r.status, "white"), ec="white", lw=1))
            text = "" if r.E is None else (f"{100 * r.E:+.1f}" + ("" if r.U_val is None else f"±{100 * r.U_val:.1f}"))
            ax.text(j + 0.5, i + 0.5, text, ha="center", va="center", fontsize=6.5)
    ax.set_xlim(0, len(windows))
    ax.set_ylim(len(rows), 0)
    ax.set_xticks(np.arange(len(windows)) + 0.5, [f"{w.id}\n{w.label}" for w in windows], fontsize=7)
    ax.set_yticks(np.arange(len(rows)) + 0.5, rows, fontsize=7)
    ax.xaxis.tick_top()
    ax.set_title(title, fontsize=9, pad=28)
    ax.legend(handles=[Patch(color=c, label=v) for v, c in COLOURS.items()], fontsize=7, ncol=5,
              loc="upper center", bbox_to_anchor=(0.5, 0.0), frameon=False)
    for side in ("top", "right", "bottom", "left"):
        ax.spines[side].set_visible(False)
    return _save(fig, out)


def matrix_table(results, windows) -> list[str]:
    """The matrix as a Markdown table: a row per quantity, a cell per window: the verdict,
    E ± U_val (relative to the reference's size over the window) and the classes."""
    lines = ["| quantity | " + " | ".join(f"{w.id} ({w.label})" for w in windows) + " |",
             "|---|" + "---|" * len(windows)]
    rows, by = [], {}
    for r in results:
        label = r.id[len("curve."):].split("@")[0]
        if label not in rows:
            rows.append(label)
        by[(label, r.id.split("@")[1])] = r
    for label in rows:
        cells = []
        for w in windows:
            r = by.get((label, w.id))
            if r is None:
                cells.append("")
            elif r.status in (curves.NOT_RUN, curves.NOT_EVALUATED):
                cells.append(r.status)
            else:
                cells.append(f"**{r.status}** {curves.fmt_interval(r)}" + (" ≠" if r.detectably_different else ""))
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def _sg_lines(rows, windows) -> list[str]:
    if not rows:
        return ["No level covers a window of the reference."]
    spacings = sorted({r["spacing"] for r in rows}, reverse=True)
    lines = ["| column | level (cm) | " + " | ".join(w.id for w in windows) + " |", "|---|---|" + "---|" * len(windows)]
    by = {(r["column"], r["spacing"], r["window"]): r for r in rows}
    for column in dict.fromkeys(r["column"] for r in rows):
        for h in spacings:
            cells = [(f"{by[(column, h, w.id)]['M']:+.3f} / {by[(column, h, w.id)]['P']:.3f}"
                      if (column, h, w.id) in by else "—") for w in windows]
            if all(c == "—" for c in cells):
                continue
            lines.append(f"| {column} | {h:.4g} | " + " | ".join(cells) + " |")
    return lines


def _singular_lines(found, u0) -> list[str]:
    if not found or not found["methods"]:
        return []
    t0, t1 = found["window"]
    lines = [f"**The edge particle ({found['probe']}) is not a validation quantity.** Its mean v_r over "
             f"{t0:g}–{t1:g} µs against ln(1/Δ), each method's levels; the slope per e-fold of 1/Δ against "
             f"(2/π)·u0 = {2 / math.pi * u0 * 1e4:.1f} m/s, the pressure-impulse corner's (a speed that grows "
             "without bound as the spacing shrinks):", "",
             "| method | levels (spacing cm: m/s) | slope per e-fold (m/s) | slope / ((2/π)·u0) |", "|---|---|---|---|"]
    for name, m in found["methods"].items():
        levels = "; ".join(f"{h:.4g}: {v * 1e4:.1f}" for h, v in zip(m["spacings"], m["values"]))
        s = m["slope_per_efold"]
        lines.append(f"| {name} | {levels} | {s * 1e4:+.1f} | {s / (2 / math.pi * u0):+.2f} |")
    return lines + [""]


def cost_rows(methods, tol, windows, reference_runs, only=None) -> list[dict]:
    """Per method (name → (levels, {record path: CPU s})) and level: its largest deviation from
    the FEM's estimates and from its own over the windows given, and whether it meets 5 % and
    1 % of them on every quantity (curves.level_deviations)."""
    fem_est = curves.estimates(reference_runs, tol, windows, "fem", only)
    out = []
    for name, (runs, cpu, method) in methods.items():
        own = curves.estimates(runs, tol, windows, method, only)
        against_fem = curves.level_deviations(runs, fem_est, tol["curves"], windows, cpu)
        against_own = curves.level_deviations(runs, own, tol["curves"], windows, cpu)
        for a, b in zip(against_fem, against_own):
            out.append({"method": name, "spacing": a["spacing"], "cpu_s": a["cpu_s"], "fem": a, "own": b})
    return out


def _word(m):
    return {True: "meets", False: "no", None: "cannot tell"}[m]


def _cost_lines(rows, windows) -> list[str]:
    span = ", ".join(w.id for w in windows)
    lines = [f"Over the windows {span} (those every method's levels cover, against the Lagrangian reference), a "
             "level meets a tolerance when every quantity of the matrix does: its distance from the estimate, "
             "with the estimate's own U added, is within it (\"no\": some quantity is outside it even with U taken "
             "off; \"cannot tell\": an estimate is not verified, or an interval crosses the tolerance). The "
             "largest deviation and the quantity that sets it are against the FEM's estimates.", "",
             "| method | level (cm) | CPU s | largest deviation from the FEM (quantity) | 5 % of the FEM | "
             "1 % of the FEM | 1 % of its own | estimates not verified (FEM / own) |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        a, b = r["fem"], r["own"]
        cpu = f"{r['cpu_s']:.3g}" if _known(r["cpu_s"]) else "not known"
        lines.append(f"| {r['method']} | {r['spacing']:.4g} | {cpu} | {100 * a['worst']:.1f} % "
                     f"({(a['worst_id'] or '—').replace('curve.', '')}) | {_word(a['meets'][0.05])} | "
                     f"{_word(a['meets'][0.01])} | {_word(b['meets'][0.01])} | {a['unverified']} / {b['unverified']} |")
    lines += ["", "| method | cheapest level meeting 5 % of the FEM | 1 % of the FEM | 1 % of its own |",
              "|---|---|---|---|"]
    for method in dict.fromkeys(r["method"] for r in rows):
        mine = [r for r in rows if r["method"] == method]
        cells = []
        for key, t in (("fem", 0.05), ("fem", 0.01), ("own", 0.01)):
            ok = [r for r in mine if r[key]["meets"][t] is True]
            if ok:
                # A level whose cost is not known (a resumed run's earlier sittings) sorts last.
                best = min(ok, key=lambda r: r["cpu_s"] if _known(r["cpu_s"]) else math.inf)
                cells.append(f"{best['spacing']:.4g} cm ({best['cpu_s']:.3g} CPU s)" if _known(best["cpu_s"]) else
                             f"{best['spacing']:.4g} cm (CPU s not known)")
            elif any(r[key]["meets"][t] is None for r in mine):
                cells.append("cannot tell")
            else:
                cells.append("none of its levels")
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return lines


def _known(cpu_s) -> bool:
    return cpu_s is not None and bool(np.isfinite(cpu_s)) and cpu_s > 0


def section(case, family: curves.Family, reference: curves.Reference, tol, out: Path, cpu=None,
            others=(), kind="finding"):
    """Markdown lines, [(figure, caption)] and the matrix's Results of the curves section.
    `cpu`: {record path: CPU s} of every level (study.csv); `others`: [(Family)] of the other
    SPH geometry, for the cost table."""
    out = Path(out)
    wins = curves.windows(tol, reference.lagrangian)
    results = curves.matrix(family, reference, tol, kind=kind)
    decl = tol["curves"]
    lines = [f"## Curves: every probe of the paper's figures over its windows ({family.name})", "",
             f"The windows, quantities and requirement U_max = {100 * decl['u_max']:g} % are declared in "
             "`comparisons/tolerances.toml` [curves], committed before the runs that judge them. In each window a "
             "probe's time mean and its value at the window's end (for the integrals beyond r = 1.2 R their rate) "
             f"are each one quantity, through the convergence procedure on each method's levels and the V&V 20 "
             "rule: PASS when |E| + U_val ≤ U_max, FAIL when |E| − U_val > U_max, otherwise INCONCLUSIVE; ≠ marks "
             "\"detectably different\" (|E| > U_val). E and U are relative to the finest reference level's "
             "largest magnitude over the window. These are findings; the gates are the Checks section's.", "",
             "| window | span | reference levels | why |", "|---|---|---|---|"]
    for w in wins:
        ref = reference.levels(w)
        sph, why = family.levels(w)
        lines.append(f"| {w.id} | {w.label} | {w.reference}: "
                     + (", ".join(f"{spacing_of(r.summary):g}" for r in ref) + " cm" if ref else "none given")
                     + "; SPH: " + (", ".join(f"{spacing_of(r.summary):.4g}" for r in
                                              sorted(sph, key=lambda r: -spacing_of(r.summary))) + " cm" if sph else why)
                     + f" | {w.reason} |")
    lines += ["", f"Verdicts: {counts_line(results)}.", ""]
    slug = family.name.lower().replace(" ", "_").replace("–", "")
    fig = matrix_figure(results, wins, f"{family.name} against the mesh reference: verdict per quantity and window "
                                       "(E ± U_val, % of the reference's size)", out / f"curves_matrix_{slug}.png")
    lines += ["The matrix is drawn in the figure \"Curves\" at the end."] + [""] + matrix_table(results, wins) + [""]
    lines += ["### Each level's Sprague–Geers M / P against the finest reference, per window", "",
              "A finding beside the verdicts: M (magnitude) and P (phase, 0 to 1) of each SPH level's curve against "
              "the finest reference level over the window; 0 / 0 is the same curve.", ""]
    lines += _sg_lines(curves.sprague_geers_rows(family, reference, tol), wins) + [""]
    lines += _singular_lines(curves.singular_finding(family, reference, tol), case.velocity)
    cost_windows = [w for w in wins if w.reference == "lagrangian"
                    and all(fam.level_sets and fam.level_sets[0] and
                            all(r.summary["t_reached"] >= w.end - curves.TIME_EPS for r in fam.level_sets[0])
                            for fam in (family, *others))]
    if cost_windows and reference.lagrangian:
        methods = {fam.name: (fam.level_sets[0], cpu, "sph") for fam in (family, *others) if fam.level_sets[0]}
        methods["r–z FEM"] = (reference.lagrangian, cpu, "fem")
        judged = {r.id for r in results if r.status in (PASS, FAIL, INCONCLUSIVE)}
        rows = cost_rows(methods, tol, cost_windows, reference.lagrangian, judged)
        lines += ["### What the curves cost", ""] + _cost_lines(rows, cost_windows) + [""]
    (out / f"curves_{slug}.json").write_text(json.dumps([r.record() for r in results], indent=1, default=str) + "\n")
    return lines, [(fig, f"Curves: the verdict of every quantity in every window, {family.name} against the mesh "
                         "reference")], results


def cpu_of(study_dirs) -> dict:
    """{record path: CPU seconds} of every run of the given studies (their study.csv)."""
    from .study_section import load

    out = {}
    for d in study_dirs:
        if not d or not (Path(d) / "study.csv").exists():
            continue
        df, _ = load(d)
        for _, r in df.iterrows():
            try:
                out[str(Path(d) / r["record"])] = float(r["cpu_s"])
            except (TypeError, ValueError):
                pass
    return out
