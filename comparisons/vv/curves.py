"""Curves judged over windows (design §6 "Curves"; ../shared/VV.md "Curves: windows, not
instants"): every probe of the paper's figures, over the windows declared in
tolerances.toml [curves] before the runs, each window's time mean and end value one
validation quantity, through the convergence procedure on each method's levels and the V&V 20
rule (comparisons/vv/validation.py).

- `Window`, `Quantity`: the declarations, resolved (`windows`, `quantities`): "lagrangian_end"
  is the earliest first inverted element of the Lagrangian reference levels, "t_ref" the
  declared horizon.
- `Reference`: the mesh reference's levels, the Lagrangian ones for the windows up to the
  Lagrangian run's end and the ALE ones after it (studies/reference.toml, read by
  `reference_levels`).
- `Family`: one SPH geometry's levels, with the level sets that reach later windows.
- `judge`: one quantity in one window (a checks Result with its numbers); `matrix`: every one.
- `sprague_geers_rows`, `singular_finding`, `curve_costs`: the findings beside the verdicts.
- `pointwise`: the convergence procedure at every sample time, for the figures' bands.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from .checks import Result, with_numbers
from .convergence import convergence, formal_order
from .metrics import on_common_times, sprague_geers
from .quantities import spacing_of
from .validation import FAIL, INCONCLUSIVE, PASS, validate

STATISTICS = ("mean", "end", "rate")
NOT_RUN, NOT_EVALUATED = "NOT RUN", "NOT EVALUATED"
# A column's report unit: (factor from the record's unit, unit).
UNITS = {"ur": (10.0, "mm"), "vr": (1e4, "m/s"), "p": (100.0, "GPa"), "outer.mass": (1e3, "mg"),
         "outer.momentum_r": (1e3, "mg·cm/µs"), "shape.front_radius": (10.0, "mm")}
TIME_EPS = 1e-6     # µs: a run "reaches" a time within this


@dataclasses.dataclass(frozen=True)
class Window:
    id: str
    start: float
    end: float
    reference: str        # "lagrangian" | "ale": which reference levels judge it
    reason: str

    @property
    def span(self):
        return (self.start, self.end)

    @property
    def label(self):
        return f"{self.start:.4g}–{self.end:.4g} µs"


@dataclasses.dataclass(frozen=True)
class Quantity:
    probe: str            # a case probe, "<probe>.ring" (the SPH's ring mean), or "" (a global column)
    column: str           # ur | vr | p, or a global history column
    statistic: str        # mean | end | rate
    reason: str = ""

    @property
    def name(self) -> str:
        return f"{self.probe}.{self.column}" if self.probe else self.column

    def id(self, window: Window) -> str:
        return f"curve.{self.name}.{self.statistic}@{window.id}"

    @property
    def label(self) -> str:
        return f"{self.name} {self.statistic}"

    @property
    def unit(self):
        return UNITS.get(self.column, (1.0, ""))

    def column_of(self, run) -> str:
        """The history column of this quantity in `run`'s record: a FEM record has no ring
        columns, and its point is the axisymmetric field the SPH's ring mean estimates."""
        if not self.probe:
            return self.column
        probe = self.probe
        if probe.endswith(".ring") and run.method != "sph":
            probe = probe[: -len(".ring")]
        return f"{probe}.{self.column}"


def quantities(tol) -> list[Quantity]:
    """The declared quantities of tolerances.toml [curves], in their order."""
    out = []
    for group in tol["curves"]["quantity"]:
        for probe in group["probes"]:
            for column in group["columns"]:
                for statistic in group["statistics"]:
                    if statistic not in STATISTICS:
                        raise ValueError(f"tolerances.toml [curves]: statistic {statistic!r}; allowed: "
                                         f"{', '.join(STATISTICS)}")
                    out.append(Quantity(probe, column, statistic, group.get("reason", "")))
    return out


def lagrangian_end(runs) -> float | None:
    """The Lagrangian run's end: the earliest end of the Lagrangian reference levels (their
    first inverted element, or their end time)."""
    ends = [float(r.summary["t_reached"]) for r in runs]
    return min(ends) if ends else None


def windows(tol, lagrangian_runs) -> list[Window]:
    """The declared windows with "lagrangian_end" and "t_ref" resolved; a window whose end
    cannot be resolved (no Lagrangian level), or that the resolution leaves empty (Lagrangian
    levels that end before it begins), is left out."""
    named = {"t_ref": float(tol["curves"]["t_ref"]), "lagrangian_end": lagrangian_end(lagrangian_runs)}
    out = []
    for w in tol["curves"]["window"]:
        start, end = (named.get(v, v) if isinstance(v, str) else float(v) for v in (w["start"], w["end"]))
        if start is None or end is None or end <= start + TIME_EPS:
            continue
        out.append(Window(w["id"], float(start), float(end), w["reference"], w.get("reason", "")))
    return out


@dataclasses.dataclass
class Reference:
    """The mesh reference's levels, finest first."""
    lagrangian: list
    ale: list

    def levels(self, window: Window) -> list:
        return self.lagrangian if window.reference == "lagrangian" else self.ale


@dataclasses.dataclass
class Family:
    """One SPH geometry's levels: `level_sets` in order of preference (the study's levels, then
    a study of the same family to a later end), each coarse to fine or in any order."""
    name: str
    level_sets: list

    def levels(self, window: Window) -> tuple[list, str]:
        """(the first level set every run of which reaches the window's end, why not): ([] and
        the reason when none does)."""
        for runs in self.level_sets:
            if runs and all(r.summary["t_reached"] >= window.end - TIME_EPS for r in runs):
                return runs, ""
        reached = [min(r.summary["t_reached"] for r in runs) for runs in self.level_sets if runs]
        return [], (f"the {self.name} levels end at {max(reached):.4g} µs, before the window's end"
                    if reached else f"no {self.name} levels")


def reference_levels(study_dirs, case) -> Reference:
    """The mesh reference of one or more reference studies (studies/reference.toml,
    studies/reference_fine.toml): the Lagrangian levels (their factorial) and the ALE levels
    (rows with fem.mode = "ale"), finest first, each of the case's physical model."""
    from .models import model_difference, physical_model
    from .runs import load_run
    from ..report.study_section import USABLE, load

    model = physical_model({"resolved_case": case.to_dict()})
    lagrangian, ale = {}, {}
    for study_dir in study_dirs:
        df, _ = load(study_dir)
        for _, row in df[df["solver"] == "fem"].iterrows():
            if row["status"] not in USABLE:
                raise ValueError(f"reference study {study_dir}: {row['record']} has status {row['status']!r}: "
                                 f"{str(row.get('message', ''))[:200]}")
            run = load_run(Path(study_dir) / row["record"], "fem")
            diff = model_difference(physical_model(run.summary), model)
            if diff:
                raise ValueError(f"reference study {study_dir}: {row['record']} solves another model: {diff}")
            run = dataclasses.replace(run, label=f"{run.label}, {run.summary['mode']}")
            target = ale if run.summary.get("mode") == "ale" else lagrangian
            target[round(spacing_of(run.summary), 12)] = run
    finest_first = lambda d: [d[k] for k in sorted(d)]     # noqa: E731
    return Reference(finest_first(lagrangian), finest_first(ale))


# --- One quantity in one window --------------------------------------------------------------

def _in_window(t, y, t0, t1):
    """(times, values) of a history over [t0, t1], its ends interpolated; ValueError where it
    does not cover the window or is not finite there."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    if t[0] > t0 + TIME_EPS or t[-1] < t1 - TIME_EPS:
        raise ValueError(f"the run covers {t[0]:.4g}–{t[-1]:.4g} µs, not {t0:.4g}–{t1:.4g} µs")
    inside = (t > t0) & (t < t1)
    ts = np.concatenate(([t0], t[inside], [t1]))
    ys = np.concatenate(([np.interp(t0, t, y)], y[inside], [np.interp(t1, t, y)]))
    if not np.isfinite(ys).all():
        raise ValueError("not finite inside the window (an eroded element's probe)")
    return ts, ys


def window_statistic(t, y, window, statistic) -> float:
    """A history's time mean over the window (trapezoid), its value at the window's end, or
    its rate (f(t1) − f(t0))/(t1 − t0)."""
    t0, t1 = window
    ts, ys = _in_window(t, y, t0, t1)
    if statistic == "mean":
        return float(np.trapezoid(ys, ts) / (t1 - t0))
    if statistic == "end":
        return float(ys[-1])
    if statistic == "rate":
        return float((ys[-1] - ys[0]) / (t1 - t0))
    raise ValueError(f"statistic {statistic!r}; allowed: {', '.join(STATISTICS)}")


def window_scale(t, y, window, statistic) -> float:
    """tolerances.toml [curves] `window_peak`: the largest |y| over the window, or for a rate
    the largest |y(t) − y(t0)| over it divided by its length."""
    t0, t1 = window
    ts, ys = _in_window(t, y, t0, t1)
    if statistic == "rate":
        return float(np.abs(ys - ys[0]).max() / (t1 - t0))
    return float(np.abs(ys).max())


def _levels_of(runs, q: Quantity, window: Window):
    """(spacings, values) of a quantity on a method's runs, finest first."""
    runs = sorted(runs, key=lambda r: spacing_of(r.summary))
    values = []
    for r in runs:
        col = q.column_of(r)
        if col not in r.history:
            raise ValueError(f"{r.label} has no column {col}")
        values.append(window_statistic(r.history["t"], r.history[col], window.span, q.statistic))
    return [spacing_of(r.summary) for r in runs], values


def judge(q: Quantity, window: Window, sph_runs, ref_runs, settings, u_max, min_levels=3, kind="finding",
          why_no_levels="", rationale=None, signal_floor=1e-3) -> Result:
    """One quantity in one window: the SPH levels' convergence against the reference levels',
    the V&V 20 verdict relative to the reference's size over the window (a checks Result with
    its numbers); NOT RUN where a method has fewer than `min_levels` levels that reach it, NOT
    EVALUATED where the quantity cannot be computed or the reference's signal over the window is
    below `signal_floor` of its largest over the run (tolerances.toml [curves])."""
    base = dict(id=q.id(window), kind=kind, rationale=rationale or q.reason)
    where = dict(quantity=f"{q.column}.{q.statistic}", probe=q.probe or None, window=list(window.span))
    short = [f"{name} has {len(g)}" for name, g in (("SPH", sph_runs), ("FEM", ref_runs)) if len(g) < min_levels]
    if short:
        return Result(run="—", value=None, limit=u_max, status=NOT_RUN, U_max=u_max,
                      detail=why_no_levels or f"needs {min_levels} levels per method ({'; '.join(short)})",
                      **base, **where)
    run = f"SPH {len(sph_runs)} levels vs FEM {len(ref_runs)} levels ({window.reference})"
    try:
        hs, vs = _levels_of(sph_runs, q, window)
        hd, vd = _levels_of(ref_runs, q, window)
        fine = min(ref_runs, key=lambda r: spacing_of(r.summary))
        scale = window_scale(fine.history["t"], fine.history[q.column_of(fine)], window.span, q.statistic)
    except ValueError as exc:
        return Result(run=run, value=None, limit=u_max, status=NOT_EVALUATED, U_max=u_max,
                      detail=f"cannot evaluate: {exc}", **base, **where)
    if below_signal_floor(fine, q, window, signal_floor, scale):
        return Result(run=run, value=None, limit=u_max, status=NOT_EVALUATED, U_max=u_max,
                      detail=(f"the reference's signal over the window is below {signal_floor:g} of its largest over the "
                              "run: not a quantity here (tolerances.toml [curves] signal_floor)"), **base, **where)
    try:
        S = convergence(hs, vs, formal_order(settings, "sph"))
        D = convergence(hd, vd, formal_order(settings, "fem"))
    except ValueError as exc:       # two levels at one spacing, or a value that is not finite
        return Result(run=run, value=None, limit=u_max, status=NOT_EVALUATED, U_max=u_max,
                      detail=f"cannot evaluate: {exc}", **base, **where)
    factor, unit = q.unit
    v = validate(S, D, u_max, scale=factor, unit=unit, relative_to=scale)
    result = Result(run=run, value=None if v.E is None else abs(v.E), limit=u_max, status=v.verdict,
                    detail=v.detail + f" (relative to the reference's {'change' if q.statistic == 'rate' else 'size'} "
                                      f"over the window, {scale * factor:.4g} {unit}" + ("/µs" if q.statistic == 'rate' else "") + ")",
                    **base)
    return with_numbers(result, v, f"{q.column}.{q.statistic}", q.probe or None, window.span)


def below_signal_floor(fine, q, window, signal_floor, scale=None) -> bool:
    """Whether the reference's signal over the window is below `signal_floor` of its largest over
    the run (tolerances.toml [curves] signal_floor): a window the signal has not reached holds
    no validation quantity and no Sprague–Geers measure. `scale`: the quantity's window scale
    (window_scale), for a rate."""
    column = fine.history[q.column_of(fine)].to_numpy(dtype=float)
    largest = float(np.nanmax(np.abs(column))) if np.isfinite(column).any() else 0.0
    if q.statistic == "rate":
        change = scale * (window.end - window.start)
    else:
        change = window_scale(fine.history["t"], fine.history[q.column_of(fine)], window.span, "mean")
    return largest == 0.0 or change < signal_floor * largest


def matrix(family: Family, reference: Reference, tol, kind="finding", min_levels=None, windows_=None) -> list[Result]:
    """Every declared quantity in every window (`judge`), the family's levels against the
    reference's for the window."""
    settings, curves = tol["convergence"], tol["curves"]
    need = int(curves.get("min_levels", 3) if min_levels is None else min_levels)
    u_max = float(curves["u_max"])
    out = []
    for w in windows_ if windows_ is not None else windows(tol, reference.lagrangian):
        sph, why = family.levels(w)
        ref = reference.levels(w)
        for q in quantities(tol):
            out.append(judge(q, w, sph, ref, settings, u_max, need, kind, why_no_levels=why,
                             signal_floor=float(curves.get("signal_floor", 0.0))))
    return out


# --- Findings beside the verdicts ------------------------------------------------------------

def sprague_geers_rows(family: Family, reference: Reference, tol, columns=None) -> list[dict]:
    """Sprague–Geers M and P of each SPH level against the finest reference level over each
    window (a finding: how each level's curve differs in size and phase), for the quantities'
    history columns (each once). [{column, window, level spacing, M, P}]."""
    out = []
    names = []
    for q in quantities(tol):
        if q.statistic != "rate" and (q.probe, q.column) not in names:
            names.append((q.probe, q.column))
    for w in windows(tol, reference.lagrangian):
        sph, _ = family.levels(w)
        ref = reference.levels(w)
        if not sph or not ref:
            continue
        fine = min(ref, key=lambda r: spacing_of(r.summary))
        for probe, column in names:
            q = Quantity(probe, column, "mean")
            if columns is not None and q.name not in columns:
                continue
            try:
                if below_signal_floor(fine, q, w, float(tol["curves"].get("signal_floor", 0.0))):
                    continue     # M is a ratio to the reference's size: meaningless where it has none
            except (KeyError, ValueError):
                continue
            for run in sorted(sph, key=lambda r: -spacing_of(r.summary)):
                try:
                    t, m, c = on_common_times(fine.history["t"], fine.history[q.column_of(fine)], run.history["t"],
                                              run.history[q.column_of(run)], w.span)
                    if not (np.isfinite(m).all() and np.isfinite(c).all()):
                        raise ValueError("not finite")
                    M, P, _ = sprague_geers(t, m, c)
                except (KeyError, ValueError):
                    continue
                out.append({"column": q.name, "window": w.id, "spacing": spacing_of(run.summary), "M": M, "P": P})
    return out


def singular_finding(family: Family, reference: Reference, tol) -> dict | None:
    """tolerances.toml [curves.singular]: the edge particle's mean radial speed over its window
    against ln(1/Δ) on each method's levels, with the fitted slope per e-fold against
    (2/π)·u0, the corner's pressure-impulse prediction. None without the declaration."""
    decl = tol["curves"].get("singular")
    if not decl:
        return None
    w = next((w for w in windows(tol, reference.lagrangian) if w.id == decl["window"]), None)
    if w is None:
        return None
    q = Quantity(decl["probe"], decl["column"], "mean")
    out = {"probe": decl["probe"], "column": decl["column"], "window": list(w.span), "methods": {}}
    sph, _ = family.levels(w)
    for name, runs in ((family.name, sph), ("FEM", reference.levels(w))):
        try:
            h, v = _levels_of(runs, q, w)
        except ValueError:
            continue
        if len(h) < 2:
            continue
        x = np.log(1.0 / np.asarray(h))
        slope = float(np.polyfit(x, np.asarray(v), 1)[0])
        out["methods"][name] = {"spacings": h, "values": v, "slope_per_efold": slope}
    return out


def pointwise(runs, column_of, t, settings, method) -> tuple[np.ndarray, np.ndarray]:
    """(the finest level's values, its uncertainty U(t)) at the times t: the convergence
    procedure on the levels at each time (NaN where a time's levels are not verified or not
    all covered). `column_of(run)` names the run's column."""
    runs = sorted(runs, key=lambda r: spacing_of(r.summary))
    t = np.asarray(t, float)
    h = [spacing_of(r.summary) for r in runs]
    values = np.full((len(runs), len(t)), np.nan)
    for k, r in enumerate(runs):
        col = column_of(r)
        if col not in r.history:
            continue
        tr, yr = r.history["t"].to_numpy(), r.history[col].to_numpy(dtype=float)
        inside = (t >= tr[0] - TIME_EPS) & (t <= tr[-1] + TIME_EPS)
        values[k, inside] = np.interp(t[inside], tr, yr)
    u = np.full(len(t), np.nan)
    if len(runs) >= 2:
        p_f = formal_order(settings, method)
        for i in range(len(t)):
            f = values[:, i]
            if not np.isfinite(f).all():
                continue
            c = convergence(h, list(f), p_f)
            if c.verified:
                u[i] = c.uncertainty
    return values[0], u


# --- Cost of the curves ----------------------------------------------------------------------

def _meets(dev, u, tol):
    """Whether a level is within `tol` of an estimate known to ±u (all relative): True when
    its whole interval is, False when none of it is, None when it cannot be told."""
    if dev + u <= tol:
        return True
    if dev - u > tol:
        return False
    return None


def level_deviations(runs, reference_conv: dict, tol_curves, windows_, cpu=None) -> list[dict]:
    """Per level of a method: its largest deviation from the reference estimates over every
    quantity and window of the matrix, and whether it meets 5 % and 1 % of them
    (`reference_conv`: {(quantity id): (Convergence, scale)}, the estimates to meet). A level
    meets a tolerance when every quantity does, with the estimate's U counted against it; it
    does not when one quantity cannot; otherwise it cannot be told (an estimate not verified,
    or an interval across the tolerance)."""
    rows = []
    for run in sorted(runs, key=lambda r: -spacing_of(r.summary)):
        worst, worst_id, verdicts = 0.0, None, {0.05: True, 0.01: True}
        unverified = 0
        for qid, ((q, w), (conv, scale)) in reference_conv.items():
            try:
                value = window_statistic(run.history["t"], run.history[q.column_of(run)], w.span, q.statistic)
            except (KeyError, ValueError):
                continue
            if conv is None or not conv.verified:
                unverified += 1
                for t_ in verdicts:
                    verdicts[t_] = False if verdicts[t_] is False else None
                continue
            dev = abs(value - conv.estimate) / scale
            u = conv.uncertainty / scale
            if dev > worst:
                worst, worst_id = dev, qid
            for t_ in verdicts:
                m = _meets(dev, u, t_)
                if m is False:
                    verdicts[t_] = False
                elif m is None and verdicts[t_] is True:
                    verdicts[t_] = None
        rows.append({"run": run, "spacing": spacing_of(run.summary), "cpu_s": (cpu or {}).get(str(run.path)),
                     "worst": worst, "worst_id": worst_id, "meets": verdicts, "unverified": unverified})
    return rows


def estimates(runs, tol, windows_, method, only=None) -> dict:
    """{quantity id: ((Quantity, Window), (Convergence or None, scale))} of a method's levels
    over the given windows: the estimates `level_deviations` measures against, relative to the
    finest level's size over each window (tolerances.toml [curves] window_peak). `only`: the
    quantity ids to take (those the matrix judged)."""
    out = {}
    p_f = formal_order(tol["convergence"], method)
    for w in windows_:
        for q in quantities(tol):
            if only is not None and q.id(w) not in only:
                continue
            try:
                h, v = _levels_of(runs, q, w)
                fine = min(runs, key=lambda r: spacing_of(r.summary))
                scale = window_scale(fine.history["t"], fine.history[q.column_of(fine)], w.span, q.statistic)
            except (KeyError, ValueError):
                continue
            if scale == 0.0 or len(h) < 2:
                continue
            out[q.id(w)] = ((q, w), (convergence(h, v, p_f), scale))
    return out


def counts(results) -> dict:
    """{verdict: how many} of a matrix."""
    out = {}
    for r in results:
        out[r.status] = out.get(r.status, 0) + 1
    return out


VERDICT_ORDER = (PASS, INCONCLUSIVE, FAIL, NOT_EVALUATED, NOT_RUN)


def fmt_interval(r: Result) -> str:
    """A matrix cell in words: E ± U_val (%), or what is missing."""
    if r.E is None:
        return "—"
    if r.U_val is None:
        return f"{100 * r.E:+.1f} % ± not verified"
    return f"{100 * r.E:+.1f} ± {100 * r.U_val:.1f} %"

