"""The ALE mesh reference in the report (design §5 ALE; reads run records only): its
convergence over three meshes, the 0–30 µs particle-8 window (the span of the paper's FEA),
and the paper's open question on the tangling of the radial-velocity lines.

An ALE record is a FEM record with `mode = "ale"`; the Lagrangian levels stay the reference
of the 0–10.95 µs checks (comparisons/vv/checks.py), the ALE levels carry the later times.
"""
from __future__ import annotations

import numpy as np

from ..report import figures
from ..vv.convergence import CELL_HEADER, convergence, formal_order
from ..vv.metrics import on_common_times, sprague_geers
from ..vv.quantities import cell, spacing_of, value_at
from .horizon import spread_of
from .tangling import WINDOW, crossing_rate_over

P8_WINDOW = (0.0, 30.0)          # µs: the span of the paper's LS-DYNA run
P8_TIME = 30.0                   # µs: p8.ur's convergence time in the ALE study
SHAPE_TIMES = (30.0, 50.0, 85.0)  # µs: the Fig. 6 frames the mesh should reach
LATE_TIME = SHAPE_TIMES[-1]


def is_ale(run) -> bool:
    return run.method == "fem" and run.summary.get("mode") == "ale"


def ale_quantities():
    """(label, unit, scale, function of a history, its time) of the ALE convergence study."""
    out = [(f"p8.ur @ {P8_TIME:g} µs", "mm", 10.0, lambda h: value_at(h, "p8.ur", P8_TIME), P8_TIME)]
    for t in SHAPE_TIMES:
        for col in ("shape.radius_body", "shape.height_body", "shape.radius"):
            out.append((f"{col} @ {t:g} µs", "cm", 1.0, lambda h, c=col, tt=t: value_at(h, c, tt), t))
        # Erosion's share (fem.ale_erosion_dt_ratio): what the body measures leave out.
        out.append((f"shape.detached_mass @ {t:g} µs", "%", 100.0,
                    lambda h, tt=t: value_at(h, "shape.detached_mass", tt), t))
    return out


def sample_cell(histories, fn, scale) -> str:
    """'mean ± spread (n)' of fn over an ensemble's members that reach its time."""
    values = []
    for h in histories:
        try:
            values.append(fn(h) * scale)
        except ValueError:
            continue
    if not values:
        return "—"
    mean, spread = spread_of(values)
    return f"{mean:.4g}" + ("" if np.isnan(spread) else f" ± {spread:.2g}") + f" ({len(values)})"


def convergence_lines(ale_runs, settings, horizon=None):
    """Markdown rows: each quantity over the ALE meshes that reach its time; after the
    horizon t_ref a sample per mesh, mean ± spread of its members, and no extrapolate."""
    lines = ["| quantity " + CELL_HEADER.replace("spacing cm", "element size cm"), "|---|---|---|---|---|---|"]
    for label, unit, scale, fn, t_q in ale_quantities():
        if horizon is not None and t_q > horizon[0]:
            cells = "; ".join(f"{size:g}: {sample_cell(hs, fn, scale)}" for size, hs in horizon[2])
            lines.append(f"| {label} ({unit}) | {cells} | sample | — | — | after t_ref = {horizon[0]:.3g} µs: "
                         "a sample (mean ± spread of the members), never an extrapolate |")
            continue
        levels = []
        for r in ale_runs:
            try:
                levels.append((spacing_of(r.summary), fn(r.history)))
            except ValueError:
                continue
        if len(levels) < 2:
            reached = ", ".join(f"{spacing_of(r.summary):g} cm to {r.summary['t_reached']:.3g} µs" for r in ale_runs)
            lines.append(f"| {label} | {'; '.join(f'{h:.4g}: {v * scale:.4g}' for h, v in levels) or '—'} | — | — | — "
                         f"| {len(levels)} mesh(es) reach this time ({reached}) |")
            continue
        conv = convergence([h for h, _ in levels], [v for _, v in levels], formal_order(settings, "fem"))
        lines.append(f"| {label} ({unit}) | " + " | ".join(conv.cells(scale)) + " |")
    return lines


def horizon_lines(horizon) -> list[str]:
    """The horizon t_ref, why, and the members' p8 u_r and detached mass on each mesh."""
    t_ref, reason, meshes = horizon
    times = [t for t in (5.0, 10.0, 20.0, 30.0, 50.0, 85.0)]
    lines = ["### The horizon of the mesh reference", "",
             f"**t_ref = {t_ref:.3g} µs**: {reason} (`comparisons/analyses/horizon.py`; the rule: the first time the "
             "ensemble spread of p8 u_r exceeds 1 %, the detached mass 1 %, or the mesh sequence reverses beyond "
             "the members' scatter or cannot be judged). After it every ALE number below is a sample, drawn grey.",
             "", "| mesh (members) | " + " | ".join(f"p8 u_r @ {t:g} µs (mm)" for t in times) + " |",
             "|---|" + "---|" * len(times)]
    for size, hs in meshes:
        cells = [sample_cell(hs, lambda h, tt=t: value_at(h, "p8.ur", tt), 10.0) for t in times]
        lines.append(f"| {size:g} cm ({len(hs)}) | " + " | ".join(cells) + " |")
    return lines + [""]


def p8_window_lines(sph, ale_ref):
    """Sprague–Geers C of every SPH resolution's p8 against the finest ALE mesh, 0–30 µs
    (over the part both cover)."""
    lines = ["| SPH run | window covered | C, p8.ur | C, p8.vr |", "|---|---|---|---|"]
    for r in sph:
        cells = []
        covered = None
        for col in ("p8.ur", "p8.vr"):
            try:
                t, ref, other = on_common_times(ale_ref.history["t"], ale_ref.history[col], r.history["t"],
                                                r.history[col], P8_WINDOW)
                cells.append(f"{sprague_geers(t, ref, other)[2]:.3f}")
                covered = f"{t[0]:.3g}–{t[-1]:.3g} µs"
            except (ValueError, KeyError) as exc:
                cells.append(f"— ({exc})")
        lines.append(f"| {r.label} | {covered or '—'} | {cells[0]} | {cells[1]} |")
    return lines


def tangling_lines(sph, ale_runs):
    """The single lines' crossing rates over 10–60 µs (raw sign changes, no ensemble): data
    only; the verdict is the tangling study's (comparisons/analyses/open_question.py)."""
    lines = ["| method | level | crossings per µs (raw) | µs of the window covered |", "|---|---|---|---|"]
    for r in sorted(sph, key=lambda r: -spacing_of(r.summary)):
        rate, covered = crossing_rate_over(r.history)
        lines.append(f"| SPH | {r.label} | {cell(rate, '.2f')} | {covered:.3g} |")
    for r in sorted(ale_runs, key=lambda r: -spacing_of(r.summary)):
        rate, covered = crossing_rate_over(r.history)
        lines.append(f"| ALE mesh | {spacing_of(r.summary):g} cm | {cell(rate, '.2f')} | {covered:.3g} |")
    return lines


# The verdict block's first line (with a verdict, or without): what a reader, and the tests,
# find the block by.
VERDICT_HEAD = "**Verdict (the open question's rule, `reports/tangling/`):** "
NO_VERDICT = "**No verdict.**"


def verdict_lines(tangling) -> list[str]:
    """The open question's verdict per window from its result.json (comparisons/analyses/open_question.py),
    or why there is none."""
    if tangling is None or "windows" not in tangling:
        return [f"{NO_VERDICT} The rule (`comparisons/analyses/open_question.py`) reads the disorder study's "
                "ensembles and the ALE levels (`make tangling-study`), whose result this report was not given "
                "(`--tangling`) or was given in an older form; raw crossings of single lines, above, count noise "
                "and depend on the time step, and decide nothing.", ""]
    from .open_question import tables

    summary = "; ".join(f"{w['window']} µs {w['line_sets']['particles']['verdict']}" for w in tangling["windows"])
    return [f"{VERDICT_HEAD}the particle lines: {summary}.", ""] + tables(tangling) + [""]


def late_shape_lines(runs, t=LATE_TIME, t_ref=None):
    """Every long run's body at time t: status, shape.radius_body, shape.height_body, KE/KE0;
    an ALE run after its horizon `t_ref` is marked a sample."""
    lines = [f"### The whole flow at {t:g} µs, every long run", "",
             "The body (the particles or live elements joined to the axis: design §4, §5) and the kinetic energy "
             "each long run still carries, at the last Fig. 6 frame; \"—\" where the run ends before it.", "",
             "| run | status, reached | shape.radius_body (cm) | shape.height_body (cm) | KE/KE0 |",
             "|---|---|---|---|---|"]
    for r in runs:
        h = r.history
        cells = []
        for col in ("shape.radius_body", "shape.height_body"):
            try:
                cells.append(f"{value_at(h, col, t):.4g}")
            except ValueError:
                cells.append("—")
        try:
            cells.append(f"{value_at(h, 'energy.kinetic', t) / float(h['energy.kinetic'].iloc[0]):.3f}")
        except (ValueError, ZeroDivisionError):
            cells.append("—")
        name = f"ALE {spacing_of(r.summary):g} cm" if is_ale(r) else r.label
        if is_ale(r) and t_ref is not None and t > t_ref:
            name += f" (a sample: after t_ref = {t_ref:.3g} µs)"
        lines.append(f"| {name} | {r.summary['status']}, {r.summary['t_reached']:.4g} µs | " + " | ".join(cells) + " |")
    return lines


def section(case, sph, ale_runs, settings, out, beside=(), horizon=None, tangling=None):
    """Markdown lines and figures of the ALE reference; ale_runs finest first; `beside`: long
    SPH runs of the other geometry, in the whole-flow table only; `horizon`: (t_ref, reason,
    ensembles) of comparisons/analyses/horizon.py, or None (then no ALE number is marked a sample, and
    the report says the horizon is not measured); `tangling`: the tangling study's result."""
    if not ale_runs:
        return (["## The mesh reference after the Lagrangian phase (ALE)", "",
                 "No ALE record was given (`--ale`), so there is no mesh reference after the Lagrangian mesh's "
                 "first inverted element.", ""], [])
    ref = ale_runs[0]
    lines = ["## The mesh reference after the Lagrangian phase (ALE)", "",
             "ALE runs (`fem.mode = \"ale\"`): " + "; ".join(
                 f"{spacing_of(r.summary):g} cm: {r.summary['status']} at {r.summary['t_reached']:.4g} µs, "
                 f"{r.summary.get('rezones', 0)} rezones, energy error {100 * r.summary['energy_relative_error']:+.2f} %, "
                 f"{r.summary.get('eroded_elements', 0)} elements eroded "
                 f"({100 * r.summary.get('eroded_mass_fraction', 0.0):.1f} % of the mass)"
                 for r in ale_runs) + ".", "",
             "An element whose stable time step falls below `fem.ale_erosion_dt_ratio` "
             f"(= {case['fem.ale_erosion_dt_ratio']:g}) of the first step's, or that folds between rezones, is "
             "eroded: it carries no more stress, its mass stays on its nodes and its internal energy is recorded as "
             "`energy.eroded`. The body measures (`shape.radius_body`, `shape.height_body`) follow the live "
             "elements still connected to the axis; `shape.detached_mass` is the rest, eroded or cut off. "
             "Where it is large the mesh reference describes the body, not the spray, and a body measure that "
             "moves with the erosion ratio is a finding of this numerical choice, not of the model.", "",
             ] + (horizon_lines(horizon) if horizon else [
                 "The horizon of the mesh reference (t_ref, `comparisons/analyses/horizon.py`) is not measured: this report "
                 "was given no ALE ensemble (`--ale-ensemble`, `make ale-ensemble`), so its late ALE numbers are "
                 "single samples whose round-off spread is unknown.", ""]) + [
             "### Convergence of the ALE reference", ""] + convergence_lines(ale_runs, settings, horizon) + [""]
    lines += [f"### Particle 8 over {P8_WINDOW[0]:g}–{P8_WINDOW[1]:g} µs (the span of the paper's FEA)", "",
              f"Sprague–Geers C against the finest ALE mesh ({spacing_of(ref.summary):g} cm):", ""]
    lines += p8_window_lines(sph, ref) + [""]
    lines += late_shape_lines(list(sph) + list(beside) + list(ale_runs), t_ref=horizon[0] if horizon else None) + [""]
    lines += [f"### The paper's open question: tangling of the v_r lines over {WINDOW[0]:g}–{WINDOW[1]:g} µs", "",
              "Raw crossings per µs of neighbouring bottom-probe radial-velocity lines (p2 … p63 by radius) in the "
              "long runs:", ""] + tangling_lines(sph, ale_runs) + [""] + verdict_lines(tangling)
    title = f"particle 8, 0–{P8_WINDOW[1]:g} µs: SPH against the ALE mesh reference"
    ur, vr = figures.p8_figures({r.label: r.history for r in sph},
                                {f"ALE {spacing_of(r.summary):g} cm": r.history for r in ale_runs},
                                out / "p8_ur_0_30.png", out / "p8_vr_0_30.png", P8_WINDOW[1], (title, title),
                                ring_means=False)
    figs = [(ur, "Particle 8's radial displacement, 0–30 µs: SPH (solid) against the ALE meshes (dashed)"),
            (vr, "Particle 8's radial velocity, 0–30 µs: SPH (solid) against the ALE meshes (dashed)")]
    return lines, figs
