"""The report's "mesh versus particle" section from a study (studies/; reads its study.csv,
the table of its run records, and study.json): each method's convergence of the first
metric, what it costs to reach it within 5 % and 1 % of the estimates, where each method
fails, and how its cost grows with resolution; three figures.

Errors are measured against the estimate of the one convergence procedure
(comparisons/vv/convergence.py) of the method's own levels and of the other method's, over the
study's default group (the runs whose non-resolution factors are at their first level), and
only where that estimate is verified: a divergent method's levels say "not verified".
"""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from impact.contract import FINISHED_STATUSES
from impact.solvers import SOLVERS

from ..vv.convergence import CELL_HEADER, convergence, formal_order
from .figures import _save
from .markdown import cell

RESOLUTION_KEYS = ("sph.resolution", "sph.spacing", "fem.element_size", "fem.refine")
METHOD = {"sph": "SPH", "fem": "FEM"}
TOLERANCES = (0.05, 0.01)
USABLE = FINISHED_STATUSES


def load(study_dir):
    """(study.csv as a frame, study.json). Key columns are read as text, as the study wrote
    them; a table from before one-at-a-time rows gets an empty `row` column."""
    study_dir = Path(study_dir)
    meta = _read_meta(study_dir / "study.json")
    keys = list(meta["factors"]) + [k for changes in meta["one_at_a_time"].values() for k in changes]
    try:
        df = pd.read_csv(study_dir / "study.csv", dtype={k: str for k in keys + ["row"]}, keep_default_na=False,
                         na_values={c: ["", "nan"] for c in NUMBER_COLUMNS + tuple(meta["metrics"])})
    except (ValueError, UnicodeDecodeError) as exc:      # pandas' ParserError and EmptyDataError among them
        raise ValueError(f"{study_dir / 'study.csv'} is not a study's table as written ({exc.__class__.__name__}: "
                         f"{str(exc).splitlines()[0] if str(exc) else ''}); run the study again to rewrite it") from None
    if "row" not in df:
        df["row"] = ""
    _check_table(study_dir, df, meta)
    return df, meta


TABLE_COLUMNS = ("solver", "status", "record", "spacing_cm")
# The columns studies/table.py writes as numbers (empty where a run has none).
NUMBER_COLUMNS = ("spacing_cm", "t_reached_us", "cpu_s", "wall_s")


def _read_meta(path: Path) -> dict:
    """study.json, with the entries the readers index: ValueError naming the file otherwise."""
    try:
        meta = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ValueError(f"{path} is not readable as a study's description ({exc.__class__.__name__}); run the study "
                         "again to rewrite it") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{path} is not a study's description (not a JSON object); run the study again")
    meta.setdefault("one_at_a_time", {})
    shapes = {"factors": dict, "one_at_a_time": dict, "metrics": list}
    bad = next((k for k, kind in shapes.items() if not isinstance(meta.get(k), kind)), None)
    if bad is None and not all(isinstance(v, dict) for v in meta["one_at_a_time"].values()):
        bad = "one_at_a_time"
    if bad is not None:
        raise ValueError(f"{path}: {bad!r} is {json.dumps(meta.get(bad))[:40]}; not a study's description as written "
                         "(run the study again to rewrite it)")
    return meta


def _check_table(study_dir: Path, df, meta):
    """A study table as its study wrote it (ValueError naming the file and what is wrong): its
    columns, every record path inside the study's own directory, and one row per record of the
    list study.json keeps (studies/table.py), so that a row edited, deleted or added by hand is
    refused rather than read as a level (or silently missing one)."""
    where = study_dir / "study.csv"
    missing = [c for c in (*TABLE_COLUMNS, *meta.get("metrics", ())) if c not in df.columns]
    if missing:
        raise ValueError(f"{where} lacks the column(s) {', '.join(missing)} its study writes; not a study's table "
                         "as written (run the study again to rewrite it)")
    for column in (c for c in (*NUMBER_COLUMNS, *meta.get("metrics", ())) if c in df.columns):
        raw = df[column]
        numbers = pd.to_numeric(raw, errors="coerce")
        odd = numbers.isna() & raw.notna() & ~raw.astype(str).str.strip().isin(["", "nan", "NaN"])
        if odd.any():
            raise ValueError(f"{where}: column {column} holds {str(raw[odd].iloc[0])!r} where its study writes a number; "
                             "not a study's table as written (run the study again to rewrite it)")
    root = study_dir.resolve()
    for record in df["record"].astype(str):
        if record and root not in (root / record).resolve().parents:
            raise ValueError(f"{where}: record {record!r} is outside the study's directory {study_dir}; a table's "
                             "records are its own runs (run the study again to rewrite it)")
    listed = meta.get("records")
    if listed is not None and sorted(map(str, listed)) != sorted(df["record"].astype(str)):
        lost = sorted(set(map(str, listed)) - set(df["record"].astype(str)))
        added = sorted(set(df["record"].astype(str)) - set(map(str, listed)))
        raise ValueError(f"{where} does not hold the rows its study wrote (study.json): "
                         + "; ".join(x for x in (f"missing {', '.join(lost[:3])}" if lost else "",
                                                 f"not written by it {', '.join(added[:3])}" if added else "",
                                                 "a row repeated" if not lost and not added else "") if x)
                         + " (run the study again to rewrite it)")


def records(study_dir, case):
    """The study's records that the report's tables read (design §6): (levels, rows).

    levels: the factorial's finished runs of the case's physical model (its default group
    when the study varies a model key), one per method and spacing: the convergence levels
    and the runs the checks judge. rows: [(row name, SPH run, FEM run or None)], the
    one-at-a-time rows (the sensitivity table), and for a negative control whose run failed,
    (row name, None, "status: message"). Raises ValueError naming what is missing."""
    from ..vv.models import model_difference, physical_model
    from ..vv.runs import load_run

    df, meta = load(study_dir)
    model = physical_model({"resolved_case": case.to_dict()})
    levels, seen = [], {}
    for _, r in df[(df["row"] == "") & df["status"].isin(USABLE)].iterrows():
        run = load_run(Path(study_dir) / r["record"], r["solver"])
        if model_difference(physical_model(run.summary), model):
            continue
        key = (run.method, round(float(r["spacing_cm"]), 12))
        if key in seen:
            raise ValueError(f"study {study_dir}: {seen[key]} and {r['record']} are both {METHOD[run.method]} runs "
                             f"at spacing {r['spacing_cm']} cm of the case's model; the convergence levels need one "
                             "per spacing (vary numerical settings in [one_at_a_time] rows instead)")
        seen[key] = r["record"]
        levels.append(dataclasses.replace(run, label=f"{run.label}, study"))   # apart from a long run
    by_row = {}
    failed_controls = []
    for _, r in df[df["row"] != ""].iterrows():
        if r["status"] not in USABLE:
            # A negative control may fail outright (its run's own checks caught it): a row
            # with no run; any other row must have finished.
            if str(r["row"]).startswith("control_") and r["solver"] == "sph":
                failed_controls.append((r["row"], None, f"{r['status']}: {str(r.get('message', ''))[:160]}"))
                continue
            raise ValueError(f"study {study_dir}: one-at-a-time row {r['row']!r} ({r['solver']}) has status "
                             f"{r['status']!r}: {str(r.get('message', ''))[:200]}")
        by_row.setdefault(r["row"], {})[r["solver"]] = load_run(Path(study_dir) / r["record"], r["solver"])
    rows = [(name, runs["sph"], runs.get("fem")) for name, runs in by_row.items() if "sph" in runs]
    return levels, rows + failed_controls


def default_group(df, meta):
    """Runs of the factorial whose non-resolution factors sit at their first level (or do
    not apply)."""
    mask = (df["row"] == "").to_numpy(copy=True)
    for key, levels in meta["factors"].items():
        if key in RESOLUTION_KEYS:
            continue
        col = df[key].astype(str)
        mask &= (col == str(levels[0])) | (col == "")
    return df[mask]


def method_levels(group, solver, metric):
    """(spacings, values, cpu seconds) of a method's usable runs with the metric, coarse to fine;
    an ensemble's members at one spacing as their mean (and a member's mean CPU seconds)."""
    g = group[(group["solver"] == solver) & group["status"].isin(USABLE)]
    g = g[np.isfinite(g[metric].astype(float)) & np.isfinite(g["spacing_cm"].astype(float))]
    g = (g.assign(spacing_cm=g["spacing_cm"].astype(float), value=g[metric].astype(float), cpu=g["cpu_s"].astype(float))
         .groupby("spacing_cm", as_index=False)[["value", "cpu"]].mean()
         .sort_values("spacing_cm", ascending=False))
    return g["spacing_cm"].to_numpy(), g["value"].to_numpy(), g["cpu"].to_numpy()


def level_spreads(rows, metric, by):
    """[(key, members, mean, spread)] of the usable runs with the metric, grouped by the column
    `by` (spacing_cm for a method's levels, row for the one-at-a-time rows): an ensemble's mean
    and spread (2σ, or the range below 5 members: comparisons/analyses/horizon.py, spread_of)."""
    from ..analyses.horizon import spread_of

    g = rows[rows["status"].isin(USABLE)]
    g = g[np.isfinite(g[metric].astype(float))]
    out = []
    for key, members in g.groupby(by, sort=False):
        mean, spread = spread_of(members[metric].astype(float).to_numpy())
        out.append((key, len(members), mean, spread))
    return out


def _spread_lines(df, group, meta) -> list[str]:
    """The ensemble's table: each level's and each row's mean and spread of every metric."""
    lines = ["### Ensemble spread", "",
             f"Every run is {meta['ensemble']['members']} members that differ only in the seed of their initial "
             "positions' perturbation (design §6, \"Ensembles\"); the tables above use the members' mean. The "
             "spread is 2σ of the members, or their range below 5.", "",
             "| method | level or row | members | " + " | ".join(f"{m} mean ± spread" for m in meta["metrics"]) + " |",
             "|---|---|---|" + "---|" * len(meta["metrics"])]
    for solver in meta["solvers"]:
        for label, rows, by in (("", group[group["solver"] == solver], "spacing_cm"),
                                ("row ", df[(df["solver"] == solver) & (df["row"] != "")], "row")):
            per_metric = [{k: (n, m, sp) for k, n, m, sp in level_spreads(rows, metric, by)} for metric in meta["metrics"]]
            keys = sorted(per_metric[0], key=float, reverse=True) if by == "spacing_cm" else list(per_metric[0])
            for key in keys:
                cells = [f"{v[key][1]:.4g} ± {v[key][2]:.2g}" if key in v else "—" for v in per_metric]
                name = f"{float(key):.4g} cm" if by == "spacing_cm" else f"{label}`{key}`"
                lines.append(f"| {METHOD[solver]} | {name} | {per_metric[0][key][0]} | " + " | ".join(cells) + " |")
    return lines + [""]


def conv_of(group, solver, metric, settings):
    h, v, _ = method_levels(group, solver, metric)
    if len(set(h)) < 2:
        return None
    return convergence(list(h), list(v), formal_order(settings, solver))


def cost_exponent(h, cpu):
    """k in cpu ∝ h^−k, least squares in log–log over distinct spacings (None below two)."""
    ok = np.isfinite(cpu) & (cpu > 0)
    if len(set(h[ok])) < 2:
        return None
    return float(np.polyfit(np.log(1.0 / h[ok]), np.log(cpu[ok]), 1)[0])


def cost_to(h, v, cpu, reference, tol, order, k):
    """CPU seconds of the cheapest run within tol of `reference`, or a prediction from the
    finest run by error ∝ h^order and cost ∝ h^−k; (seconds, how)."""
    if not np.isfinite(reference) or reference == 0.0:
        return math.nan, "no reference"
    err = np.abs(v / reference - 1.0)
    within = err <= tol
    if within.any():
        i = int(np.argmin(np.where(within & np.isfinite(cpu), cpu, np.inf)))
        return float(cpu[i]), f"run at {h[i]:.4g} cm (error {100 * err[i]:.2f} %)"
    f = int(np.argmin(h))
    if order is None or k is None or k <= 0 or not np.isfinite(cpu[f]) or err[f] == 0:
        return math.nan, f"not reached (best {100 * err.min():.2f} %)"
    h_need = h[f] * (tol / err[f]) ** (1.0 / order)
    return float(cpu[f] * (h[f] / h_need) ** k), (f"predicted at {h_need:.3g} cm (finest run {h[f]:.4g} cm is "
                                                   f"{100 * err[f]:.2f} % off; error ∝ h^{order:.2f}, cost ∝ h^−{k:.2f})")


def _figures(df, group, meta, convs, out):
    """The study's three figures, [(path, caption)]: convergence, sensitivity, trade-off."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return [_convergence_figure(plt, group, meta, convs, out), _sensitivity_figure(plt, df, group, meta, out),
            _tradeoff_figure(plt, group, meta, convs, out)]


def _convergence_figure(plt, group, meta, convs, out):
    """Each metric's change between successive levels against spacing, per method; with an
    ensemble, each finer level's spread of its members beside it (that of their mean is smaller
    by √members)."""
    metrics = meta["metrics"]
    fig, axes = plt.subplots(1, len(metrics), figsize=(5 * len(metrics), 4), squeeze=False)
    for ax, metric in zip(axes[0], metrics):
        for solver in meta["solvers"]:
            conv = convs.get((solver, metric))
            if conv is None:
                continue
            h = np.array(conv.spacings[:-1])
            change = np.abs(np.diff(np.array(conv.values)))
            order = "" if conv.order is None else f", order {conv.order:.2f}"
            line, = ax.loglog(h, np.maximum(change, 1e-300), "o-", label=f"{METHOD[solver]} ({conv.klass}{order})")
            if meta.get("ensemble"):
                spread = {round(float(k), 12): sp for k, _, _, sp in
                          level_spreads(group[group["solver"] == solver], metric, "spacing_cm")}
                sp = np.array([spread.get(round(float(x), 12), np.nan) for x in h])
                ax.loglog(h, sp, "x--", color=line.get_color(), label=f"{METHOD[solver]}: ensemble spread")
        ax.set_xlabel("spacing of the finer level (cm)")
        ax.set_ylabel(f"|change of {metric}| between successive levels")
        ax.set_title(f"convergence of {metric}")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    return (_save(fig, out / "study_convergence.png"), "Study: each metric's change between successive "
            "levels against spacing (log–log), with each method's class and observed order"
            + ("; dashed, the finer level's ensemble spread (of its members; that of their mean is smaller by "
               "√members)" if meta.get("ensemble") else ""))


def _sensitivity_figure(plt, df, group, meta, out):
    """The first metric's change from each factor's first to its last level, and of each
    one-at-a-time row against the default run at its spacing."""
    metric = meta["metrics"][0]
    labels, values = [], []
    for key, levels in meta["factors"].items():
        if key in RESOLUTION_KEYS or len(levels) < 2:
            continue
        for solver in meta["solvers"]:
            if key.split(".")[0] in SOLVERS and key.split(".")[0] != solver:
                continue
            rows = df[(df["solver"] == solver) & df["status"].isin(USABLE) & (df["row"] == "")]
            for other, lv in meta["factors"].items():
                if other != key and other not in RESOLUTION_KEYS:
                    rows = rows[(rows[other].astype(str) == str(lv[0])) | (rows[other].astype(str) == "")]
            if rows.empty:
                continue
            finest = rows["spacing_cm"].astype(float).min()
            rows = rows[rows["spacing_cm"].astype(float) == finest]
            first = rows[rows[key].astype(str) == str(levels[0])][metric].astype(float)
            last = rows[rows[key].astype(str) == str(levels[-1])][metric].astype(float)
            if first.empty or last.empty or first.mean() == 0:
                continue
            labels.append(f"{METHOD[solver]}: {key}\n{levels[0]} → {levels[-1]}")
            values.append(100.0 * (last.mean() / first.mean() - 1.0))     # an ensemble's members: their mean
    errors = [0.0] * len(values)
    # The one-at-a-time rows: each against the default group's run of its method at its spacing
    # (an ensemble's members as their mean, its spread as the bar's error).
    rows = df[(df["row"] != "") & df["status"].isin(USABLE)]
    for solver in meta["solvers"]:
        mine = rows[rows["solver"] == solver]
        for name, n, mean, spread in level_spreads(mine, metric, "row"):
            spacing = float(mine[mine["row"] == name]["spacing_cm"].iloc[0])
            twin = group[(group["solver"] == solver) & group["status"].isin(USABLE)
                         & np.isclose(group["spacing_cm"].astype(float), spacing)][metric].astype(float)
            twin = twin[np.isfinite(twin)]
            if twin.empty or twin.mean() == 0.0:
                continue
            labels.append(f"{METHOD[solver]}: {name}" + (f" ({n})" if n > 1 else ""))
            values.append(100.0 * (mean / twin.mean() - 1.0))
            errors.append(100.0 * spread / abs(twin.mean()) if n > 1 else 0.0)
    fig, ax = plt.subplots(figsize=(max(5, 1.6 * len(labels) + 2), 4))
    ax.bar(range(len(values)), values, yerr=errors, color="tab:blue", ecolor="k", capsize=3)
    ax.set_xticks(range(len(values)), labels, fontsize=7)
    ax.axhline(0, color="k", lw=0.5)
    ax.set_ylabel(f"change of {metric} (%)")
    ax.set_title("sensitivity: each factor from its first to its last level (finest spacing); each row",
                 fontsize=8)
    return (_save(fig, out / "study_sensitivity.png"), f"Study: the change of {metric} from each factor's "
            "first to its last level, the others at their first, at each method's finest spacing; and of each "
            "one-at-a-time row against the default run at its spacing (an ensemble's mean, its spread as the "
            "error bar, the members in brackets)")


def _tradeoff_figure(plt, group, meta, convs, out):
    """Each run's error against its CPU seconds, with the Pareto front (verified estimates only)."""
    metric = meta["metrics"][0]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), squeeze=False)
    for ax, against in zip(axes[0], ("own", "other")):
        points = []
        for solver in meta["solvers"]:
            ref_solver = solver if against == "own" else next((s for s in meta["solvers"] if s != solver), None)
            conv = convs.get((ref_solver, metric)) if ref_solver else None
            h, v, cpu = method_levels(group, solver, metric)
            if conv is None or not conv.verified or len(v) == 0:
                continue      # only verified estimates are references
            err = np.abs(v / conv.estimate - 1.0)
            ax.loglog(cpu, np.maximum(err, 1e-6), "o", label=METHOD[solver])
            points += list(zip(cpu, err))
        points = sorted(p for p in points if np.isfinite(p[0]))
        front, best = [], math.inf
        for c, e in points:
            if e < best:
                front.append((c, e))
                best = e
        if front:
            ax.step(*zip(*front), where="post", color="k", lw=0.8, label="Pareto front")
        for tol in TOLERANCES:
            ax.axhline(tol, color="0.6", lw=0.5, ls=":")
        ax.set_xlabel("CPU seconds")
        ax.set_ylabel(f"relative error of {metric}")
        ax.set_title("against each method's own estimate" if against == "own"
                     else "against the other method's estimate")
        if points:
            ax.legend(fontsize=8)
    return (_save(fig, out / "study_tradeoff.png"), "Study: the trade-off, each run's error against its "
            "CPU seconds, with the Pareto front (against verified estimates only)")


def with_reference(df, meta, reference_dirs):
    """The study's table with the FEM levels of the mesh reference (studies/reference.toml's
    factorial, its Lagrangian levels) in place of its own FEM runs, when reference studies are
    given: every table of the report takes its FEM levels from one place."""
    if not reference_dirs:
        return df, meta
    frames = [df[df["solver"] != "fem"]]
    for d in reference_dirs:
        ref, _ = load(d)
        ref = ref[(ref["solver"] == "fem") & (ref["row"] == "")].copy()
        ref["record"] = [str(Path(d) / r) for r in ref["record"]]
        frames.append(ref)
    out = pd.concat(frames, ignore_index=True)
    for column in out.columns:            # a key column one table lacks: "" as a study writes it
        if out[column].dtype == object:
            out[column] = out[column].fillna("")
    meta = dict(meta, solvers=list(dict.fromkeys([*meta["solvers"], "fem"])))
    return out, meta


def section(study_dir, settings, out, reference_dirs=()):
    """Markdown lines and [(figure, caption)] of the study's mesh-versus-particle section (its
    FEM levels the mesh reference's, when `reference_dirs` are given)."""
    df, meta = with_reference(*load(study_dir), reference_dirs)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    group = default_group(df, meta)
    metric = meta["metrics"][0]
    t_metric = (f"{meta['metric_time_us']:g} µs" if meta.get("metric_time_us") is not None
                else (meta.get("t_end") or "each run's end"))
    convs = {(s, m): conv_of(group, s, m, settings) for s in meta["solvers"] for m in meta["metrics"]}
    counts = df["status"].value_counts().to_dict()
    n_rows = int((df["row"] != "").sum())
    lines = [f"## Mesh versus particle (study `{meta['name']}`)", "",
             f"{len(df)} runs ({', '.join(f'{n} {s}' for s, n in counts.items())}"
             + (f"; {n_rows} of them one-at-a-time rows" if n_rows else "") + "); every run is a row of "
             f"`{Path(study_dir) / 'study.csv'}`. Metrics at {t_metric}; the default group has the "
             "non-resolution factors at their first levels: "
             + (", ".join(f"{k} = {v[0]}" for k, v in meta["factors"].items() if k not in RESOLUTION_KEYS) or "all runs")
             + ".", "",
             f"### Convergence of {metric}", "",
             "| method " + CELL_HEADER, "|---|---|---|---|---|---|"]
    for solver in meta["solvers"]:
        conv = convs[(solver, metric)]
        lines.append(f"| {METHOD[solver]} | " + (" | ".join(conv.cells()) if conv else
                                                 "fewer than two usable spacings | — | — | — | —") + " |")
    exponents = {solver: cost_exponent(*[method_levels(group, solver, metric)[k] for k in (0, 2)])
                 for solver in meta["solvers"]}
    lines += ["", "What each method's levels cost to meet the curves within 5 % and 1 % is judged over every probe and "
              "window of the matrix, not at one instant: the table \"What the curves cost\" of the Curves section."]
    lines += ["", "### How cost grows with resolution", "", "| method | fitted k in CPU s ∝ spacing^−k | runs |",
              "|---|---|---|"]
    for solver in meta["solvers"]:
        h, _, cpu = method_levels(group, solver, metric)
        k = exponents[solver]
        lines.append(f"| {METHOD[solver]} | {'—' if k is None else f'{k:.2f}'} | "
                     + "; ".join(f"{a:.4g} cm: {b:.3g} s" for a, b in zip(h, cpu)) + " |")
    lines += ["", "### Where each method fails", "", "| method | run | spacing (cm) | status | at (µs) | message |",
              "|---|---|---|---|---|---|"]
    failures = df[~df["status"].isin(["complete"])]
    # An ensemble's members that fail alike are one line: the first member's record and message.
    family = failures["record"].astype(str).str.replace(r"-member=\d+$", "", regex=True)
    for _, runs in failures.groupby([family, failures["status"]], sort=False):
        r = runs.iloc[0]
        msg = cell(str(r.get("message", ""))[:160])     # a message is text, never a cell break
        # A lost or unreadable run has no time reached (an empty cell), never a number.
        reached = (pd.to_numeric(runs["t_reached_us"], errors="coerce").dropna() if "t_reached_us" in runs
                   else pd.Series(dtype=float))
        at = (f"{reached.min():.4g}–{reached.max():.4g}" if len(runs) > 1 and len(reached)
              else r.get("t_reached_us", ""))
        lines.append(f"| {METHOD.get(r['solver'], r['solver'])} | `{r['record']}`"
                     + (f" and {len(runs) - 1} more members" if len(runs) > 1 else "")
                     + f" | {r.get('spacing_cm', '')} | {r['status']} | {at} | {msg} |")
    if failures.empty:
        lines.append("| — | every run completed | | | | |")
    lines.append("")
    if meta.get("ensemble"):
        lines += _spread_lines(df, group, meta)
    return lines, _figures(df, group, meta, convs, out)
