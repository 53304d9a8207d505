"""The report of a case: figures, metrics table, statuses, deviations, phases (design §6).

Writes `report.md` and a self-contained `index.html` (figures embedded as data URIs) into
the output directory, from run records only.
"""
from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import shutil
from pathlib import Path

from impact.contract import RecordError
from impact.provenance import code_version, library_versions

from . import curve_figures, curve_report, figures
from ..vv import curves
from ..vv.checks import (DEFAULT_CONTROL, control_name, controls_caught, evaluate, failing_gates, format_table,
                     group_controls, load_tolerances, must_fail_text, negative_controls, resolving_power)
from ..vv.convergence import convergence_of
from ..vv.quantities import CONVERGENCE_QUANTITIES, spacing_of
from ..analyses import late_flow, mesh_reference
from ..analyses.phases import PAPER_BOUNDARIES, find_phases
from .markdown import cell, table_safe, to_html
from .render import cross_sections, render_deformation
from ..vv.runs import fem_levels

DEVIATIONS = [
    "Kernel normalisation: eq. (11) with 1/(πh³) integrates to 1.6 in 3D; Johnson's quadratic kernel normalised in 3D, 5/(4πh³)(3q²/16 − 3q/4 + 3/4), is used.",
    "Momentum: eq. (7) lacks the squares; v̇_I = Σ m_J (σ_I/ρ_I² + σ_J/ρ_J²)·∇W_IJ is used.",
    "Smoothing length: eq. (13) lacks the dimension; dh/dt = (h/3)∇·v is used (h ∝ ρ^(−1/3)).",
    "EOS: eq. (14)'s denominator is squared (LS-DYNA form), which reproduces the linear Us–up Hugoniot exactly; E is internal energy per initial volume.",
]


def convergence_section(case, sph, fem_runs, tol, out, paper_point=None):
    """Markdown lines and the figure of the two methods' convergence, and the V&V 20
    comparison of each quantity (comparisons/vv/convergence.py, comparisons/vv/validation.py)."""
    from ..vv.convergence import CELL_HEADER
    from ..vv.validation import validate

    settings = tol["convergence"]
    u_max = {c["quantity"]: c["u_max"] for c in tol["check"] if "u_max" in c}
    lines = ["## Convergence", "",
             "Each quantity at every level, classified by R = ε21/ε32 of the finest three: monotone convergent "
             "(0 < R < 1: Celik's observed order, Roache's Fs = 1.25 only where it is within 10 % of the formal "
             "order p_f ("
             + ", ".join(f"{m.upper()} {p:g}" for m, p in settings["formal_order"].items())
             + "), else Fs = 3 with p = min(max(0.5, p_obs), p_f)), oscillatory "
             "(R < 0: the fine value ± half the range, no extrapolate) or divergent (R ≥ 1: not verified). "
             "The second table compares the methods as ASME V&V 20 does: E = finest SPH − finest FEM, "
             "U_val = √(U_SPH² + U_FEM²), and the verdict against the U_max declared in tolerances.toml.", "",
             "| quantity | method " + CELL_HEADER, "|---|---|---|---|---|---|---|"]
    studies = {}
    summary = []
    for key, (label, scale, unit, _) in CONVERGENCE_QUANTITIES.items():
        studies[label] = {}
        for method, group in (("SPH", sph), ("FEM", fem_runs)):
            try:
                conv = convergence_of(group, case, key, settings, method.lower())
            except (ValueError, KeyError) as exc:
                lines.append(f"| {label} | {method} | — | — | — | — | {exc} |")
                studies[label][method] = None
                continue
            studies[label][method] = conv
            lines.append(f"| {label}{f' ({unit})' if unit else ''} | {method} | " + " | ".join(conv.cells(scale)) + " |")
        if paper_point is not None and all(paper_point is not r for r in sph):
            try:
                value = CONVERGENCE_QUANTITIES[key][3](paper_point.history, case) * scale
                lines.append(f"| {label} | SPH, the paper's layout (not a level) | {spacing_of(paper_point.summary):.4g}: "
                             f"{value:.4g} | — | — | — | the paper's own point, beside the family |")
            except (KeyError, ValueError):
                pass
        s_, f_ = studies[label].get("SPH"), studies[label].get("FEM")
        if s_ is None:
            continue
        exact = case.water_hammer_pressure() if key == "plateau" else None
        if f_ is None and exact is None:
            continue
        v = validate(s_, None if exact is not None else f_, u_max.get(key, math.nan), exact=exact, scale=scale,
                     unit=unit)
        against = "exact ρ0·Us·u" if exact is not None else "FEM"
        e = "—" if v.E is None else f"{100 * v.E:+.2f} %"
        u = "—" if v.U_val is None else f"{100 * v.U_val:.2f} %"
        summary.append(f"| {label} | {against} | {e} | {u} | {100 * v.U_max:.3g} % | **{v.verdict}** |")
    lines += ["", "| quantity | against | E | U_val | U_max | verdict |", "|---|---|---|---|---|---|"]
    lines += summary + [""]
    path = figures.convergence(studies, out / "convergence.png")
    return lines, (path, "Convergence: the change between successive levels against spacing, log–log, SPH and FEM")


def negative_controls_section(case, controls, failed, fem_runs, tol, declared=None, reference=None,
                              unchanged_gates=None, unchanged_curves=None):
    """Markdown lines: what each negative control (declared in its study's [controls] before
    its runs) gets from the validation gates and from the curve matrix over the windows its
    levels cover, whether it does what it must, and the resolving power of the gates (the
    smallest model change of a declared sweep that they FAIL where they PASS the unchanged SPH
    family: `unchanged_gates`, `unchanged_curves`, its check and curve Results)."""
    declared = declared or {}
    results = negative_controls(case, controls, fem_runs, tol, min_levels=2, declared=declared)
    caught = controls_caught(results, failed, declared)
    curve_results = {}
    if reference is not None:
        for name, runs in controls.items():
            if len(runs) >= 2:
                found = curves.matrix(curves.Family(f"control {name}", [runs]), reference, tol, min_levels=2)
                curve_results[name] = [r for r in found if r.status != curves.NOT_RUN]
    ids = [r.id for r in next(iter(results.values()))]
    must = [n for n, ok in caught.items() if ok is not None]
    lines = ["## Negative controls", "",
             "Each control is declared, with the verdict it must get, in its study's `[controls]` before its runs "
             "(`studies/*.toml`). Discretisation controls make a numerical choice worse; model-error controls "
             "change a physical key in the SPH only and are judged against the unchanged mesh reference, the one "
             "comparison of two models the workbench allows. Each is judged by the same gates and rule as the SPH "
             "(with as many levels as it has), and on the curve matrix over the windows its levels cover. "
             f"Of the {len(must)} that must FAIL, {sum(1 for n in must if caught[n])} do; "
             f"{len(caught) - len(must)} are reported with whatever verdict they get.", "",
             "| control | kind | levels | must FAIL | " + " | ".join(ids) + " | curves | outcome |",
             "|---|---|---|---|" + "---|" * len(ids) + "---|---|"]
    for name, rs in results.items():
        entry = declared.get(name, DEFAULT_CONTROL)
        n = len(controls[name])
        cells = [f"{r.status}" + ("" if r.E is None else f" ({curves.fmt_interval(r)})") for r in rs]
        must_text = must_fail_text(entry)
        outcome = {True: "yes", False: "**no**", None: "reported"}[caught[name]]
        crv = curve_report.counts_line(curve_results[name]) if name in curve_results else "—"
        lines.append(f"| {name} | {entry['kind']} | {n} | {must_text} | " + " | ".join(cells) + f" | {crv} | {outcome} |")
    lines += ["", "Each gate cell: the verdict (E ± U_val on the levels that finished). Curves: the matrix's "
              "verdicts over the windows the control's levels cover."]
    for name, why in failed.items():
        lines.append(f"- {name}: a level failed outright, caught by the run's own checks ({'; '.join(why)}).")
    power = resolving_power(declared, results, curve_results, unchanged_gates, unchanged_curves)
    if power:
        lines += ["", f"**Resolving power in {power['key']}.** The sweep of declared model changes (each in the SPH "
                  "only), smallest first: the gates and the curve quantities that FAIL it. A FAIL detects the "
                  "change only where the same quantity PASSes the unchanged SPH family on the same reference; "
                  "a FAIL where the unchanged family does not PASS either is listed apart and not counted.", "",
                  "| change of the key | control | gates FAILed | curve quantities FAILed | FAILed, not counted |",
                  "|---|---|---|---|---|"]

        def listed(ids):
            return (f"{len(ids)}" + (f" ({', '.join(x.replace('curve.', '') for x in ids[:4])}"
                                     + (", …" if len(ids) > 4 else "") + ")" if ids else ""))
        for step in power["steps"]:
            lines.append(f"| {100 * step['change']:+.0f} % | {step['control']} | "
                         f"{', '.join(step['gates_failed']) or 'none'} | {listed(step['curves_failed'])} | "
                         f"{listed(step['gates_not_counted'] + step['curves_not_counted'])} |")

        def said(found, what):
            if not found:
                return f"no change of the sweep is detected by the {what}"
            return (f"the smallest change the {what} detect (FAIL) is {100 * found['change']:+.0f} % "
                    f"({found['control']})" + ("" if found["monotone"] else ", though a larger change is not detected"))
        lines += ["", f"So {said(power['gates'], 'gates')}; {said(power['curves'], 'curve quantities')}.", ""]
    return lines + [""]


def sensitivity_section(case, main_sph, fem, sph_levels, rows, tol, window, study_dir):
    """Markdown lines of the sensitivity table: each row's effect against the SPH's own
    numerical uncertainty (the convergence procedure on the SPH levels)."""
    from ..analyses.sensitivity import evaluate_rows, table

    uncertainty = {}
    for key in ("p8.ur", "p8.vr_1_5"):
        try:
            uncertainty[key] = convergence_of(sph_levels, case, key, tol["convergence"], "sph").relative_uncertainty
        except (KeyError, ValueError):
            uncertainty[key] = None
    evaluated = evaluate_rows(case, main_sph, fem, rows, window, uncertainty)
    lines = ["## Sensitivity at the paper's 1472 particles", "",
             f"The one-at-a-time rows of the study `{study_dir}`: one factor changed per row from the default case, "
             "over the study's end time. Each row's p8 u_r and v_r are compared with the default row's: an effect "
             "larger than the SPH's own numerical uncertainty U_SPH (the convergence procedure on the SPH levels) "
             "is one that resolution cannot explain. C is the Sprague–Geers error of p8 against a FEM run of the "
             f"row's own physical model on the paper mesh, over {window[0]:g}–{window[1]:g} µs.", ""]
    return lines + table(evaluated, uncertainty) + [""]


def _on_case_mesh(fem_runs, case):
    """The FEM run whose element size is nearest the case's own mesh (None if none)."""
    size = case["fem.element_size"] / case["fem.refine"]
    return min(fem_runs, key=lambda r: abs(spacing_of(r.summary) - size), default=None)


def _versions_text(versions: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in versions.items())


def provenance(runs) -> str:
    """One line: the versions of Python and the numerical libraries the records were made with
    (their summaries' `versions`), stated once, and every record made with other versions, or
    written before records kept them, named."""
    now = library_versions()
    other = [r for r in runs if r.summary.get("versions") not in (None, now)]
    missing = [r for r in runs if r.summary.get("versions") is None]
    text = f"Records made with {_versions_text(now)}" if len(other) + len(missing) < len(runs) else \
        f"This report was written with {_versions_text(now)}"
    text += "" if other or missing else " (every record)."
    if other:
        text += "; **other versions**: " + "; ".join(f"{r.label}: {_versions_text(r.summary['versions'])}"
                                                     for r in other)
    if missing:
        text += (f"; **versions not recorded** (records written before records kept them) by {len(missing)} of "
                 f"{len(runs)} records: " + ", ".join(r.label for r in missing))
    return text + ("." if other or missing else "")


@dataclasses.dataclass
class Selection:
    """Which runs each part of the report reads (build's docstring says why)."""
    runs: list            # the long runs behind the figures of the whole flow
    levels: list          # the convergence levels
    long_sph: list        # the long SPH runs, coarse resolution first
    sph: list             # the SPH levels, coarse first
    fem_runs: list        # the FEM levels, finest first
    ale_runs: list        # the ALE records, finest first
    ale_main: object      # the ALE run on the case's own mesh
    fem_long: object      # that, or the longest Lagrangian run
    fem_paper: object     # the FEM level on the case's own mesh
    main_sph: object      # the paper's own resolution over the whole flow
    paper_point: object   # the paper's 1472-particle layout (not a level of the family)
    shown: list           # every run the runs table lists

    @property
    def fem(self):
        return self.fem_runs[0] if self.fem_runs else None     # the finest mesh: the reference


def select(case, runs, levels, ale_runs) -> Selection:
    long_sph = sorted([r for r in runs if r.method == "sph"], key=lambda r: r.resolution)
    sph = sorted([r for r in levels if r.method == "sph"], key=lambda r: r.resolution)
    fem_runs = fem_levels(levels)
    ale_runs = fem_levels(ale_runs)
    # Fig. 6, 7 and the phases take the ALE run nearest the case's own mesh,
    # else the longest Lagrangian run (which stops at its first inverted element).
    ale_main = _on_case_mesh(ale_runs, case)
    fem_long = ale_main or (max(fem_runs, key=lambda r: r.summary["t_reached"]) if fem_runs else None)
    paper_point = next((r for r in long_sph + sph if str(r.summary.get("layout", "")).startswith("paper:")), None)
    shown = runs + [r for r in levels if all(r is not x for x in runs)]
    return Selection(runs, levels, long_sph, sph, fem_runs, ale_runs, ale_main, fem_long,
                     _on_case_mesh(fem_runs, case), long_sph[0], paper_point, shown)


def family_of(sph_levels, late_levels=()) -> curves.Family:
    """The SPH family of the report's levels (its geometry's name), with a later-ending level set."""
    rz = any(r.summary.get("geometry") == "axisymmetric" for r in sph_levels)
    return curves.Family("r–z SPH" if rz else "3D SPH", [list(sph_levels), list(late_levels)])


def flow_figures(sel: Selection, out: Path, family, reference, tol, results, t_ref=None) -> list:
    """Figs. 2–7 and the energy balance: [(path, caption)]. Figs. 3, 4, 5 and 7 draw the finest
    SPH and mesh levels with their uncertainty bands, the windows and their verdicts
    (comparisons/report/curve_figures.py); `t_ref`: the mesh reference's horizon, after which Fig. 7
    draws the ALE run in lighter colours."""
    main_sph = sel.main_sph
    h_fem = reference.lagrangian[0].history if reference.lagrangian else (sel.fem.history if sel.fem else None)
    fem_name = (f"FEM {spacing_of(reference.lagrangian[0].summary):g} cm" if reference.lagrangian else "FEM")
    figs = [(figures.fig2_pressure(main_sph.history, out / "fig2_pressure.png", h_fem),
             f"Fig. 2: pressure at p2, p21, p63 in layers 1, 8, 12 ({main_sph.label} solid, {fem_name} dashed), 0–3 µs")]
    figs.append((curve_figures.radial_velocity_panels(family, reference, tol, results, out / "fig3_radial_velocity.png",
                                                      f"Fig. 3 — radial velocity of the bottom probes, 0–3 µs: "
                                                      f"{family.name} against the Lagrangian mesh reference", 3.0),
                 f"Fig. 3: radial velocity of the bottom probes p1 … p63, 0–3 µs, the finest {family.name} level ± "
                 "U_S(t) and the finest Lagrangian mesh ± U_D(t), the windows shaded with each probe's verdict on "
                 "its mean v_r"))
    for column, name, title in (("ur", "fig4_p8_ur.png", "Fig. 4 — radial displacement of particle 8"),
                                ("vr", "fig5_p8_vr.png", "Fig. 5 — radial velocity of particle 8")):
        figs.append((curve_figures.p8_figure(family, reference, tol, results, column, out / name, title,
                                             paper_point=sel.paper_point),
                     f"{title.split(' — ')[0]}: {title.split(' — ')[1]} at its material point, 0–10.95 µs: the finest "
                     f"{family.name} level ± U_S(t) (coarser levels thin, the paper's 1472-particle layout dash-dotted) "
                     "against the finest Lagrangian mesh ± U_D(t) (coarser meshes thin), the windows shaded with the "
                     "verdicts on the mean and the end value"))
    if main_sph.snapshots:
        fem_name = ("ALE" if sel.fem_long.summary.get("mode") == "ale" else "Lagrangian FEM") if sel.fem_long else "FEM"
        path, _ = cross_sections(main_sph.snapshots, sel.fem_long.snapshots if sel.fem_long else None,
                                 out / "fig6_cross_sections.png", t_ref=t_ref, fem_name=fem_name)
        figs.append((path, f"Fig. 6: the r–z cross-section at the snapshot times, {main_sph.label}'s particles at "
                           f"(r, z) on the right and the {fem_name} mesh mirrored on the left (eroded elements grey), "
                           "coloured by speed on one scale, each frame zoomed to that time's extent at equal aspect "
                           "with a length scale; a mesh frame after the horizon t_ref is marked a sample"))
    paths, renderer = render_deformation(main_sph.snapshots, out)
    if paths:
        figs.append((paths[-1], f"Fig. 6 in 3D: {main_sph.label}'s particles as spheres coloured by speed "
                                f"({renderer}), each frame's camera fitted to its body, with a ruler in cm"))
    long_fem = sel.ale_runs[0] if sel.ale_runs else None      # the finest ALE mesh given
    t_end = float(main_sph.summary["t_reached"])
    figs.append((curve_figures.radial_velocity_panels(
        family, reference, tol, results, out / "fig7_radial_velocity_long.png",
        f"Fig. 7 — radial velocity of the bottom probes, 0–{t_end:g} µs: {family.name} against the ALE mesh reference",
        t_end, long_sph=main_sph, long_fem=long_fem, t_ref=t_ref, reference_kind="ale"),
        f"Fig. 7: radial velocity of the bottom probes over the whole SPH run: the long run {main_sph.label} thin, "
        f"the finest {family.name} level ± U_S(t) over its span, the finest ALE mesh level ± U_D(t) dashed to t_ref"
        + (f" = {t_ref:.3g} µs, and after it {long_fem.label} ({spacing_of(long_fem.summary):g} cm) in lighter "
           "colours, a sample there" if long_fem is not None and t_ref is not None else "")
        + "; the windows shaded with each probe's verdict on its mean v_r"))
    figs.append((figures.energy_balance({r.label: r.history for r in sel.shown}, out / "energy_balance.png"),
                 "Energy balance of every run, relative to the initial total"))
    return figs


def header_section(case, sel: Selection, study_dir) -> list[str]:
    """The title, the case, the provenance and the runs table."""
    lines = [f"# {case.name}: SPH against FEM", "",
             f"Code version `{code_version()}`. Case `{case.source}`: R = {case.radius} cm, H = {case.height} cm, "
             f"u = {case.velocity * 1e4:g} m/s, ρ0 = {case.rho0} g/cm³; ρ0·Us·u = {case.water_hammer_pressure():.5g} Mbar, "
             f"Us = {case.shock_speed():.5g} cm/µs.", "",
             provenance(sel.shown + [r for r in sel.ale_runs if all(r is not x for x in sel.shown)]), "",
             "## Runs", "",
             "The long runs behind the figures of the whole flow"
             + (f", then the convergence levels of the study `{study_dir}` (read through its study.csv), which the "
                "checks, Figs. 4 and 5 and the convergence table use" if sel.levels is not sel.runs else "") + ".", "",
             "| run | record | status | reached | steps | wall | energy error |", "|---|---|---|---|---|---|---|"]
    for r in sel.shown:
        s = r.summary
        lines.append(f"| {r.label} | `{r.path}` | {s['status']} | {s['t_reached']:.4g} µs | {s['steps']} | "
                     f"{s['wall_s']:.1f} s | {100 * s.get('energy_relative_error', float('nan')):+.2f} % |")
        if s["status"] != "complete":
            lines.append(f"|  | {cell(s['message'])} | | | | | |")
    return lines


# What each headline gate measures, in the words of the findings box (comparisons/tolerances.toml).
HEADLINE = {"validation.p8.ur": "p8 radial displacement at 10.95 µs",
            "validation.p8.vr_1_5": "p8 mean radial velocity over 1–5 µs",
            "validation.p8.ring.ur": "p8's ring-mean radial displacement at 10.95 µs",
            "validation.ke.ratio": "kinetic energy KE/KE0 at 10.95 µs",
            "verification.plateau": "the water-hammer plateau pressure"}


def findings_section(family_name: str, results, curve_results) -> list[str]:
    """The box the page opens with (issue: a report leads with what it found): each headline
    verdict in one line with E ± U_val, the curves counted by result with their FAILs by
    name, and every other gate that did not PASS, by name."""
    box = [f"**{family_name} against the axisymmetric FEM.** PASS: the whole interval E ± U_val lies inside "
           "U_max; FAIL: it lies outside; INCONCLUSIVE: the levels cannot decide (design §6).", ""]
    for r in results:
        if r.id in HEADLINE:
            box.append(f"- {HEADLINE[r.id]} (`{r.id}`): **{r.status}**"
                       + (f", E = {curves.fmt_interval(r)} against U_max = {100 * r.U_max:g} %"
                          if r.E is not None and r.U_max is not None else f" ({r.detail[:120]})"))
    if curve_results:
        fails = [r for r in curve_results if r.status == "FAIL"]
        box.append(f"- every probe over its windows (the curves): {curve_report.counts_line(curve_results)}"
                   + ("; FAIL: " + ", ".join(f"`{r.id.removeprefix('curve.')}` ({curves.fmt_interval(r)})"
                                             for r in fails) if fails else ""))
    others = [r for r in results if r.kind == "gate" and r.status != "PASS" and r.id not in HEADLINE]
    box.append("- the other gates: " + curve_report.counts_line([r for r in results if r.kind == "gate"
                                                                  and r.id not in HEADLINE])
               + ("; not passing: " + ", ".join(f"`{r.id}` ({r.status})" for r in others) if others else ""))
    return ["## Findings", ""] + [f"> {line}" if line else ">" for line in box] + [""]


def contents_lines(lines: list[str]) -> list[str]:
    """A table of contents: every section (## heading) of `lines`, linked to its anchor."""
    from .markdown import heading_anchors

    titles = [line[3:].strip() for line in lines if line.startswith("## ")]
    return ["## Contents", ""] + [f"- [{t}](#{a})" for t, a in zip(titles, heading_anchors(titles))] + [""]


def inputs_section(study_dir, reference_dirs, other_studies, late_levels, ale_runs, horizon, tangling,
                   cpu) -> list[str]:
    """Which make targets made what this report read, with their CPU seconds where a study
    table keeps them, and which sections need more than `make report` (marked so)."""
    def cpu_in(directory):
        total = sum(v for k, v in (cpu or {}).items() if directory and k.startswith(str(directory)))
        return f"{total:,.0f} CPU s" if total else "—"

    ale_sizes = sorted({round(spacing_of(r.summary), 6) for r in ale_runs})
    rows = [("the convergence levels, sensitivity rows and 3D controls", "make report (studies/paper.toml)",
             study_dir, study_dir is not None),
            *[("the mesh reference", "make report (studies/reference*.toml)", d, True) for d in reference_dirs],
            *[("the other SPH geometry's study", "make report", d, True) for d in other_studies],
            ("the 3D family past 10.95 µs (the last curve windows)", "make sph3d-late (not make report)", None,
             bool(late_levels)),
            ("the ALE meshes beside the paper's 0.01 cm (" + ", ".join(f"{h:g}" for h in ale_sizes) + " cm)",
             "make ale-study for 0.02 and 0.005 cm (not make report)", None, len(ale_sizes) > 1),
            ("the horizon t_ref from the ALE ensembles", "make ale-ensemble (not make report)", None,
             horizon is not None),
            ("the open question's verdict (tangling)", "make tangling-study (not make report)", None,
             tangling is not None)]
    lines = ["## What built this report", "",
             "Each input, the make target that makes it and whether this report had it. The inputs that "
             "`make report` does not make feed parts of two sections: \"The mesh reference after the Lagrangian "
             "phase (ALE)\" (the ALE meshes, the horizon, the tangling verdict) and the curves' windows past "
             "10.95 µs of the 3D family; without them those parts are left out or say what is missing.", "",
             "| input | made by | in this report | cost |", "|---|---|---|---|"]
    for what, target, directory, present in rows:
        lines.append(f"| {what} | {target} | {'yes' if present else 'no'}"
                     + (f" (`{directory}`)" if directory else "") + f" | {cpu_in(directory)} |")
    return lines + [""]


def figure_lines(figs, out: Path) -> list[str]:
    """Each figure of a section, with its caption, where the section ends."""
    lines = []
    for path, caption in figs:
        lines += [f"![{caption}]({Path(path).relative_to(out)})", "", f"*{caption}*", ""]
    return lines


def checks_section(results) -> list[str]:
    """The checks table and, in words, what the V&V 20 gates find."""
    gates = [r for r in results if r.kind == "gate"]
    findings = [r for r in results if r.kind == "finding"]
    lines = ["", "## Checks", "",
             f"Gates: {curve_report.counts_line(gates)}; findings: {curve_report.counts_line(findings)} (a finding "
             "never fails the build; NOT RUN fails nothing). Limits and their reasons are declared in "
             "`comparisons/tolerances.toml`."
             + (" Gates not passing: " + ", ".join(f"{r.id} ({r.status})" for r in failing_gates(results)) + "."
                if failing_gates(results) else ""), "", format_table(results), ""]
    judged = [r for r in results if r.id.startswith("validation.")]
    if judged:
        def said(r):
            word = {"PASS": "agree", "FAIL": "differ", "INCONCLUSIVE": "cannot decide"}.get(r.status, r.status.lower())
            return f"{r.id}: **{word}** ({r.detail.split('; ', 1)[-1]})"
        lines += ["What this workbench finds: the paper says SPH and FEA \"agree well\" for particle 8. In the "
                  "form of ASME V&V 20, " + "; ".join(said(r) for r in judged) + ". \"Agree\" is said only where "
                  "the whole model-error interval lies inside the requirement, |E| + U_val ≤ U_max; \"differ\" "
                  "only where it lies wholly outside, |E| − U_val > U_max.", ""]
    return lines


def phases_section(sel: Selection, out: Path) -> tuple[list[str], tuple]:
    """The flow phases of the SPH and the ALE mesh against the paper's, and their figure."""
    boundaries, centres, rate = find_phases(sel.main_sph.history)
    ale_boundaries = find_phases(sel.ale_main.history)[0] if sel.ale_main else (None, None, None)
    fig = (figures.phases(sel.main_sph.history, centres, rate, list(boundaries), list(PAPER_BOUNDARIES),
                          out / "phases.png"),
           "Flow phases: radial-velocity lines, their crossing rate, boundaries found (solid) and the paper's (dashed)")

    def fmt(t):
        return "not found" if t is None else f"{t:.3g} µs"

    lines = ["## Flow phases", "",
             "Read off the radial-velocity lines of the bottom probes, SPH and the ALE mesh reference "
             "(definitions in `comparisons/analyses/phases.py`; the ALE column reads only as far as its run reaches):", "",
             "| boundary | SPH | ALE mesh | paper |", "|---|---|---|---|",
             f"| end of impact, steady flow begins | {fmt(boundaries[0])} | {fmt(ale_boundaries[0])} | 0.7 µs |",
             f"| neighbouring lines tangle | {fmt(boundaries[1])} | {fmt(ale_boundaries[1])} | 10 µs |",
             f"| new steady flow | {fmt(boundaries[2])} | {fmt(ale_boundaries[2])} | 60 µs |", ""]
    return lines, fig


REPORT_MARKER = ".jetbench-report"


def claim_report_out(out: Path):
    """Make `out` a report's directory, as a run's --out is checked (impact/out_dir.py): a new
    path, an empty directory, or a directory a report wrote (its marker REPORT_MARKER). A link,
    a file or a directory of anything else is RecordError, before anything is written."""
    out = Path(out)
    allowed = "allowed: a new path, an empty directory, or a report's directory (it holds .jetbench-report)"
    if out.is_symlink():
        raise RecordError(f"--out {out} is a symbolic link (to {os.readlink(out)}); nothing was written; {allowed}")
    if out.exists() and not out.is_dir():
        raise RecordError(f"--out {out} is a file, not a report's directory; nothing was written; {allowed}")
    if out.is_dir() and any(out.iterdir()):
        marker = out / REPORT_MARKER
        if marker.is_symlink() or not marker.is_file():
            shown = ", ".join(sorted(p.name for p in out.iterdir())[:5])
            raise RecordError(f"--out {out} is a directory that no report wrote (it holds {shown}); nothing was "
                              f"written; {allowed}")
        return
    out.mkdir(parents=True, exist_ok=True)
    (out / REPORT_MARKER).write_text("a report of python -m comparisons report; its files are rewritten by the next\n")


@contextlib.contextmanager
def staged_report(out: Path):
    """Build the report in `.OUT.jetbench-partial-PID` beside `out` and move each file into
    `out` only when the whole report is written, so that a report that stops half-way (a
    damaged record read late, a full disk) leaves `out` as it was, never part new and part old."""
    stage = out.with_name(f".{out.name}.jetbench-partial-{os.getpid()}")
    shutil.rmtree(stage, ignore_errors=True)      # this process's own name only
    stage.mkdir(parents=True)
    try:
        yield stage
        for path in sorted(stage.iterdir()):
            os.replace(path, out / path.name)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def build(case, runs, out_dir, sensitivity_rows=None, ale_runs=(), study_dir=None, levels=None, other_studies=(),
          beside=(), horizon=None, tangling=None, reference=None, reference_dirs=(), late_levels=(), declared=None,
          cpu=None, other_levels=(), late_flow_levels=()) -> tuple[Path, list]:
    """Write every figure and the report; return (report.md path, check results).

    `runs`: the long runs behind the figures of the whole flow (Figs. 2, 3, 6, 7, phases,
    the ALE section); `levels`: the convergence levels, which the checks, Figs. 4 and 5 and
    the convergence table read (a study's records, comparisons/report/study_section.py: records;
    by default `runs`); `sensitivity_rows`: [(name, SPH run, FEM run or None)], the study's
    one-at-a-time rows and the negative controls' rows; `ale_runs`: ALE records
    (comparisons/analyses/mesh_reference.py), the mesh reference after the Lagrangian phase;
    `study_dir`: the study's directory, whose study.csv gives the "mesh versus particle"
    section; `other_studies`: studies of the other SPH geometry, for the three-method section
    (comparisons/report/methods_section.py); `beside`: long SPH runs of the other geometry, in the
    whole-flow table at 85 µs only; `horizon`: (t_ref, reason, [(element size, member
    histories)]) of the ALE ensembles (comparisons/analyses/horizon.py); `tangling`: the tangling
    study's result (comparisons/analyses/open_question.py), or None. `reference`: the mesh reference
    (comparisons/vv/curves.py: Reference; studies/reference.toml, from `reference_dirs`), whose
    Lagrangian levels then are the FEM levels of every table; `late_levels`: the SPH family to
    a later end (its last curve windows); `declared`: the negative controls' declarations
    (study.json [controls]); `cpu`: {record path: CPU s}; `other_levels`: the other SPH
    geometry's levels, for the cost of the curves; `late_flow_levels`: the SPH levels to 90 µs of the
    late flow's table (comparisons/analyses/late_flow.py: section)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tol = load_tolerances()
    window = tuple(tol["window"]["compare"])
    levels = runs if levels is None else levels
    if reference is not None:     # the reference's Lagrangian levels replace any other FEM level
        levels = [r for r in levels if r.method != "fem"] + list(reference.lagrangian)
    sel = select(case, runs, levels, ale_runs)
    if reference is None:
        reference = curves.Reference(list(sel.fem_runs), [r for r in sel.ale_runs
                                                          if r.summary["t_reached"] >= tol["curves"]["t_ref"]])
    results = evaluate(case, sel.levels, tol)
    family = family_of(sel.sph, [r for r in late_levels if r.method == "sph"])
    curve_lines, curve_figs, curve_results = curve_report.section(
        case, family, reference, tol, out, cpu=cpu,
        others=[family_of([r for r in other_levels if r.method == "sph"])] if other_levels else ())
    t_ref = horizon[0] if horizon else (tangling or {}).get("t_ref", tol["curves"]["t_ref"])
    flow_figs = flow_figures(sel, out, family, reference, tol, curve_results, t_ref)
    phase_lines, phase_fig = phases_section(sel, out)
    # Each figure sits at the end of its own section (the paper's figures in theirs).
    head = header_section(case, sel, study_dir) + inputs_section(
        study_dir, reference_dirs, other_studies, late_levels, sel.ale_runs, horizon, tangling, cpu)
    lines = (head[:1] + findings_section(family.name, results, curve_results) + ["<contents>"] + head[1:]
             + checks_section(results)
             + ["## The paper's figures and the whole flow", "",
                "Figs. 2–7 of the paper rebuilt from the long runs and the levels, and the energy balance of "
                "every run.", ""] + figure_lines(flow_figs, out)
             + curve_lines + figure_lines(curve_figs, out) + phase_lines + figure_lines([phase_fig], out))
    ale_lines, ale_figs = mesh_reference.section(case, sel.long_sph, sel.ale_runs, tol["convergence"], out,
                                                 beside=beside, horizon=horizon, tangling=tangling)
    lines += ale_lines + figure_lines(ale_figs, out)
    lines += late_flow.section(late_flow_levels, sel.ale_runs, horizon, tol)
    conv_lines, conv_fig = convergence_section(case, sel.sph, sel.fem_runs, tol, out, sel.paper_point)
    lines += conv_lines + figure_lines([conv_fig], out)
    controls, failed_controls = group_controls(sensitivity_rows)
    sensitivity_rows = [row for row in sensitivity_rows or [] if not control_name(row[0])]
    if controls:
        lines += negative_controls_section(case, controls, failed_controls, sel.fem_runs, tol, declared, reference,
                                           unchanged_gates=results, unchanged_curves=curve_results)
    if sensitivity_rows:
        default_sph = sel.paper_point or next((r for r in sel.sph if r.resolution == case["sph.resolution"]),
                                              sel.sph[0])
        lines += sensitivity_section(case, default_sph, sel.fem_paper, sel.sph, sensitivity_rows, tol, window,
                                     study_dir)
    if study_dir is not None:
        from .study_section import section as study_section

        study_lines, study_figs = study_section(study_dir, tol["convergence"], out, reference_dirs=reference_dirs)
        lines += study_lines + figure_lines(study_figs, out)
        if other_studies:
            from .methods_section import section as methods_section

            methods_lines, methods_figs = methods_section([*reference_dirs, study_dir, *other_studies],
                                                          tol["convergence"], out)
            lines += methods_lines + figure_lines(methods_figs, out)
    lines += ["## Deviations from the paper", ""] + [f"{i + 1}. {d}" for i, d in enumerate(DEVIATIONS)] + [""]
    at = lines.index("<contents>")
    lines[at:at + 1] = contents_lines(lines[at + 1:])
    md = out / "report.md"
    title = f"{case.name}: {family.name} against the axisymmetric FEM"
    lines[0] = f"# {title}"
    md.write_text("\n".join(table_safe(lines)) + "\n")
    (out / "index.html").write_text(to_html(lines, out, title=title))
    (out / "checks.json").write_text(json.dumps([r.record() for r in results + curve_results], indent=1,
                                                default=str) + "\n")
    return md, results
