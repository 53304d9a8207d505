"""The paper's curve figures with what judges them (design §6 "Curves"): Figs. 3, 4, 5 and 7
draw the finest SPH level ± U_S(t) and the finest mesh level ± U_D(t) as bands (the
convergence procedure at every sample time, comparisons/vv/curves.py: pointwise), shade the
declared windows and write each window's verdict on the plot.

Record units: t in µs, u_r in cm (× 10 → mm), v_r in cm/µs (× 1e4 → m/s).
"""
from __future__ import annotations

import numpy as np
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.colors import to_rgb  # noqa: E402

from ..vv import curves  # noqa: E402
from .figures import CM_PER_US_TO_M_PER_S, CM_TO_MM, VR_COLOURS, VR_PROBES, _save  # noqa: E402
from ..vv.quantities import spacing_of  # noqa: E402

SHORT = {"PASS": "PASS", "FAIL": "FAIL", "INCONCLUSIVE": "INC.", "NOT RUN": "not run", "NOT EVALUATED": "n/e"}
WINDOW_SHADES = ("0.93", "0.97")
SAMPLES = 400           # times at which the bands are computed, over a panel's span


def lighter(colour, amount=0.55):
    """The colour mixed towards white by `amount`."""
    r, g, b = to_rgb(colour)
    return (r + (1 - r) * amount, g + (1 - g) * amount, b + (1 - b) * amount)


def _band(ax, runs, column_of, t, settings, method, scale, colour, label, style="-", zorder=3):
    """The finest level of `runs` over t with its U(t) band; returns whether it was drawn."""
    if not runs:
        return False
    fine, u = curves.pointwise(runs, column_of, t, settings, method)
    if not np.isfinite(fine).any():
        return False
    ax.fill_between(t, (fine - u) * scale, (fine + u) * scale, color=colour, alpha=0.18, lw=0, zorder=zorder - 1)
    ax.plot(t, fine * scale, color=colour, ls=style, lw=1.4, label=label, zorder=zorder)
    return True


def _levels_to(family, t_max):
    """The family's first level set that reaches t_max, else the one that reaches farthest (the
    3D family's later-ending set for Fig. 7 past 10.95 µs)."""
    sets = [runs for runs in family.level_sets if runs]
    if not sets:
        return []
    reach = [min(r.summary["t_reached"] for r in runs) for runs in sets]
    return next((runs for runs, t in zip(sets, reach) if t >= t_max), sets[reach.index(max(reach))])


def _windows(ax, windows, t_max, verdicts, note=None):
    """Shade each window inside [0, t_max] and write its verdicts (a list of short strings)
    at its top: across a window wide enough for them, upright in a narrow one (a 0.7 µs window
    on a 90 µs axis), so that neighbouring windows' verdicts do not overprint. `note`: one text
    over all the windows instead (p63, which holds no validation quantity)."""
    shown = [w for w in windows if w.start < t_max]
    if note and shown:
        ax.text(0.01, 0.98, note, transform=ax.transAxes, ha="left", va="top", fontsize=6, color="0.2", zorder=5)
    for k, w in enumerate(shown):
        ax.axvspan(w.start, min(w.end, t_max), color=WINDOW_SHADES[k % 2], zorder=0, lw=0)
        text = verdicts.get(w.id)
        if text:
            narrow = (min(w.end, t_max) - w.start) / t_max < 0.1
            ax.text(0.5 * (w.start + min(w.end, t_max)), 0.98, text.replace("\n", " · ") if narrow else text,
                    transform=ax.get_xaxis_transform(), ha="center", va="top", fontsize=5.5 if narrow else 6,
                    rotation=90 if narrow else 0, color="0.2", zorder=5)


def _verdict_text(results, quantity_name, statistics=("mean", "end")):
    """{window id: "mean PASS / end INC."} of one quantity's results."""
    out = {}
    for r in results:
        left, window = r.id[len("curve."):].split("@")
        name, statistic = left.rsplit(".", 1)
        if name == quantity_name and statistic in statistics:
            out.setdefault(window, []).append(f"{statistic} {SHORT.get(r.status, r.status)}")
    return {k: "\n".join(v) for k, v in out.items()}


def p8_figure(family, reference, tol, results, column, out, title, t_max=10.95, paper_point=None):
    """Figs. 4 and 5: p8's `column` (ur | vr) to t_max: every SPH level thin, the finest ± U_S(t),
    the finest Lagrangian mesh ± U_D(t) dashed, the windows shaded with their verdicts."""
    scale, unit = (CM_TO_MM, "mm") if column == "ur" else (CM_PER_US_TO_M_PER_S, "m/s")
    settings = tol["convergence"]
    t = np.linspace(0.0, t_max, SAMPLES)
    fig, ax = plt.subplots(figsize=(8, 4.8))
    sph = _levels_to(family, t_max)
    for run in sorted(sph, key=lambda r: -spacing_of(r.summary))[:-1]:
        part = run.history[run.history["t"] <= t_max]
        ax.plot(part["t"], part[f"p8.{column}"] * scale, color="tab:blue", lw=0.7, alpha=0.45, zorder=2)
    for run in reference.lagrangian[1:]:
        part = run.history[run.history["t"] <= t_max]
        ax.plot(part["t"], part[f"p8.{column}"] * scale, color="0.45", ls="--", lw=0.7, alpha=0.6, zorder=2)
    if paper_point is not None:
        part = paper_point.history[paper_point.history["t"] <= t_max]
        ax.plot(part["t"], part[f"p8.{column}"] * scale, color="tab:purple", lw=1.0, ls="-.",
                label=f"{paper_point.label}, the paper's layout", zorder=2)
    if sph:
        fine = min(sph, key=lambda r: spacing_of(r.summary))
        _band(ax, sph, lambda r: f"p8.{column}", t, settings, "sph", scale, "tab:blue",
              f"{family.name} finest ({fine.label}) ± U_S(t); coarser levels thin")
    if reference.lagrangian:
        _band(ax, reference.lagrangian, lambda r: f"p8.{column}", t, settings, "fem", scale, "black",
              f"FEM finest ({spacing_of(reference.lagrangian[0].summary):g} cm) ± U_D(t); coarser meshes thin",
              style="--")
    _windows(ax, curves.windows(tol, reference.lagrangian), t_max, _verdict_text(results, f"p8.{column}"))
    ax.set_xlim(0.0, t_max)
    ax.set_xlabel("t (µs)")
    ax.set_ylabel(f"{'radial displacement' if column == 'ur' else 'radial velocity'} of p8 ({unit})")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    return _save(fig, out)


def radial_velocity_panels(family, reference, tol, results, out, title, t_max, long_sph=None, long_fem=None,
                           t_ref=None, reference_kind="lagrangian"):
    """Figs. 3 and 7: one panel per bottom probe (p1 … p63), v_r to t_max: the finest SPH level ±
    U_S(t) in the probe's colour and the finest mesh level ± U_D(t) dashed (the Lagrangian
    levels, or for Fig. 7 the ALE levels to t_ref); `long_sph` and `long_fem` continue past the
    levels thin, the mesh in a lighter shade of the probe's colour after t_ref (a sample there);
    the windows shaded with each probe's verdicts (p63: not a validation quantity)."""
    settings = tol["convergence"]
    t = np.linspace(0.0, t_max, SAMPLES)
    fig, axes = plt.subplots(2, 3, figsize=(15, 7.6), sharex=True, sharey=True)
    wins = curves.windows(tol, reference.lagrangian)
    ref_runs = reference.lagrangian if reference_kind == "lagrangian" else reference.ale
    for ax, probe, colour in zip(axes.flat, VR_PROBES, VR_COLOURS):
        column = f"{probe}.vr"
        if long_sph is not None and column in long_sph.history:
            part = long_sph.history[long_sph.history["t"] <= t_max]
            ax.plot(part["t"], part[column] * CM_PER_US_TO_M_PER_S, color=colour, lw=0.6, alpha=0.6, zorder=2,
                    label=f"{long_sph.label} (long run)")
        if long_fem is not None and column in long_fem.history:
            h = long_fem.history
            cut = t_ref if t_ref is not None else np.inf
            after = h[(h["t"] >= cut) & (h["t"] <= t_max)]
            ax.plot(after["t"], after[column] * CM_PER_US_TO_M_PER_S, color=lighter(colour), ls="--", lw=1.1,
                    zorder=2, label=f"{long_fem.label} after t_ref (a sample)" if t_ref is not None else None)
        sph = [r for r in _levels_to(family, t_max) if column in r.history]
        if sph:
            span = min(r.summary["t_reached"] for r in sph)
            ts = t[t <= span]
            _band(ax, sph, lambda r: column, ts, settings, "sph", CM_PER_US_TO_M_PER_S, colour,
                  f"{family.name} finest ± U_S(t)")
        refs = [r for r in ref_runs if column in r.history]
        if refs:
            span = min(r.summary["t_reached"] for r in refs)
            ts = t[t <= span]
            _band(ax, refs, lambda r: column, ts, settings, "fem", CM_PER_US_TO_M_PER_S, "0.15",
                  f"FEM finest ({spacing_of(refs[0].summary):g} cm, {reference_kind}) ± U_D(t)", style="--")
        if probe == "p63":
            _windows(ax, wins, t_max, {}, note="the corner: not validated (flux and front radius are)")
        else:
            _windows(ax, wins, t_max, _verdict_text(results, column, ("mean",)))
        if t_ref is not None and t_ref < t_max:
            ax.axvline(t_ref, color="0.4", lw=0.8, ls=":")
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_title(f"{probe}", fontsize=9)
        ax.set_xlim(0.0, t_max)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, loc="lower right")
    for ax in axes[1]:
        ax.set_xlabel("t (µs)")
    for ax in axes[:, 0]:
        ax.set_ylabel("radial velocity (m/s)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    return _save(fig, out)
