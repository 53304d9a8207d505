"""The paper's history figures (Figs. 2–5 and 7), the energy balance and the flow phases.

Each function takes already-loaded history DataFrames (impact.records.read_history) and an
output path, writes one PNG and returns its path. SPH curves are solid; when a FEM history
is given its curves are dashed in the same colours (FEM records use the same column names).
Record units: t in µs, p in Mbar (×100 → GPa), vr in cm/µs (×1e4 → m/s).
"""
from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

DPI = 120
MBAR_TO_GPA = 100.0
CM_PER_US_TO_M_PER_S = 1e4
FIG2_GROUPS = {  # layer -> colour map: red, green, blue shades as in the paper
    "L1": "Reds", "L8": "Greens", "L12": "Blues"}
FIG2_RINGS = ("p2", "p21", "p63")
VR_PROBES = ("p1", "p2", "p8", "p21", "p39", "p63")
VR_COLOURS = ("black", "tab:red", "tab:orange", "tab:green", "tab:blue", "tab:purple")


def _plot_probes(ax, histories, columns, colours, scale, t_max=None):
    """Draw `columns` (label, column) of each (history, linestyle); skip missing columns."""
    drawn = False
    for frame, style in histories:
        if frame is None:
            continue
        part = frame if t_max is None else frame[frame["t"] <= t_max]
        for (label, col), colour in zip(columns, colours):
            if col not in part:
                continue
            ax.plot(part["t"], part[col] * scale, color=colour, linestyle=style, lw=1.3,
                    label=label if style == "-" else None)
            drawn = True
    return drawn


def _finish(fig, ax, out, title, ylabel, with_fem, t_range, names=("SPH", "FEM"), outside=False):
    ax.set_title(title)
    ax.set_xlabel("t (µs)")
    ax.set_ylabel(ylabel)
    ax.set_xlim(*t_range)
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.grid(alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    if with_fem:
        handles += [Line2D([], [], color="0.3", ls="-"), Line2D([], [], color="0.3", ls="--")]
        labels += list(names)
    if handles and outside:       # beside the axes: the long lines cross everywhere inside
        ax.legend(handles, labels, fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    elif handles:
        ax.legend(handles, labels, fontsize=8, ncol=2 if len(handles) > 6 else 1)
    return _save(fig, out)


def fig2_pressure(history_sph, out, history_fem=None):
    """Paper Fig. 2: pressure propagation at p2, p21, p63 in layers 1, 8, 12, 0–3 µs."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    columns, colours = [], []
    for layer, cmap in FIG2_GROUPS.items():
        shades = plt.get_cmap(cmap)([0.5, 0.7, 0.95])
        for ring, shade in zip(FIG2_RINGS, shades):
            columns.append((f"{ring}_{layer}", f"{ring}_{layer}.p"))
            colours.append(shade)
    _plot_probes(ax, [(history_sph, "-"), (history_fem, "--")], columns, colours,
                 MBAR_TO_GPA, t_max=3.0)
    return _finish(fig, ax, out, "Fig. 2 — pressure propagation", "pressure (GPa)",
                   history_fem is not None, (0.0, 3.0))


def _radial_velocity(histories, out, title, t_range):
    fig, ax = plt.subplots(figsize=(7, 4.5))
    columns = [(p, f"{p}.vr") for p in VR_PROBES]
    _plot_probes(ax, histories, columns, VR_COLOURS, CM_PER_US_TO_M_PER_S, t_max=t_range[1])
    with_fem = any(h is not None for h, style in histories if style == "--")
    return _finish(fig, ax, out, title, "radial velocity (m/s)", with_fem, t_range)


def fig3_radial_velocity_short(history_sph, out, history_fem=None):
    """Paper Fig. 3: radial velocity of bottom-layer particles 1, 2, 8, 21, 39, 63, 0–3 µs."""
    return _radial_velocity([(history_sph, "-"), (history_fem, "--")], out,
                            "Fig. 3 — radial velocity, 0–3 µs", (0.0, 3.0))


def fig7_radial_velocity_long(history_sph, out, history_fem=None, sph_name="SPH", fem_name="FEM", t_ref=None):
    """Paper Fig. 7: radial velocity of the same six probes over the whole run (to 90 µs);
    the ALE mesh reference (`history_fem`) dashed, as far as it reaches, and grey after its
    horizon `t_ref` (comparisons/analyses/horizon.py), where it is a sample; the legend, naming the
    SPH resolution and the mesh, outside the curves."""
    t_end = float(history_sph["t"].max())
    fig, ax = plt.subplots(figsize=(9, 4.5))
    columns = [(p, f"{p}.vr") for p in VR_PROBES]
    if history_fem is not None and t_ref is not None:
        after = history_fem[history_fem["t"] >= t_ref]
        _plot_probes(ax, [(after, "--")], columns, ["0.72"] * len(columns), CM_PER_US_TO_M_PER_S, t_max=t_end)
        history_fem = history_fem[history_fem["t"] <= t_ref]
        ax.axvline(t_ref, color="0.5", lw=0.8, ls=":")
        ax.text(t_ref, 1.0, f" t_ref = {t_ref:.3g} µs: the mesh a sample after (grey)", transform=ax.get_xaxis_transform(),
                fontsize=7, va="top", color="0.35")
    _plot_probes(ax, [(history_sph, "-"), (history_fem, "--")], columns, VR_COLOURS,
                 CM_PER_US_TO_M_PER_S, t_max=t_end)
    return _finish(fig, ax, out, f"Fig. 7 — radial velocity, 0–{t_end:g} µs: {sph_name}"
                   + (f" against {fem_name}" if history_fem is not None else ""), "radial velocity (m/s)",
                   history_fem is not None, (0.0, t_end), names=(sph_name, fem_name), outside=True)


CM_TO_MM = 10.0
SPH_COLOURS = ("tab:blue", "tab:red", "tab:green", "tab:orange", "tab:purple", "tab:brown",
               "tab:pink", "tab:olive", "tab:cyan")
PHASE_PROBES = VR_PROBES
PAPER_PHASE_BOUNDARIES = (0.7, 10.0, 60.0)


def _save(fig, out):
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=DPI)
    plt.close(fig)
    return out


FEM_GREYS = ("black", "0.35", "0.6")


def _fem_band(fem_histories, column, t_max):
    """(t, low, high): the finest FEM history ± its change from the next mesh, where two are
    given (the mesh's numerical uncertainty, drawn as a band); None otherwise."""
    frames = [f for f in fem_histories.values() if f is not None and column in f]
    if len(frames) < 2:
        return None
    fine, next_ = frames[0], frames[1]
    part = fine[fine["t"] <= t_max]
    t = part["t"].to_numpy()
    change = np.abs(part[column].to_numpy() - np.interp(t, next_["t"], next_[column]))
    return t, part[column].to_numpy() - change, part[column].to_numpy() + change


def _p8_figure(sph_histories, fem_histories, qty, scale, out, title, ylabel, t_max, ring_means):
    fig, ax = plt.subplots(figsize=(7, 4.5))
    band = _fem_band(fem_histories, f"p8.{qty}", t_max)
    if band is not None:
        ax.fill_between(band[0], band[1] * scale, band[2] * scale, color="0.85", lw=0,
                        label=f"{next(iter(fem_histories))}: ± its change from the next mesh")
    for (label, frame), colour in zip(sph_histories.items(), SPH_COLOURS * 10):
        if frame is None:
            continue
        part = frame[frame["t"] <= t_max]
        if f"p8.{qty}" in part:
            ax.plot(part["t"], part[f"p8.{qty}"] * scale, color=colour, ls="-", lw=1.4,
                    label=label)
        if ring_means and f"p8.ring.{qty}" in part:
            ax.plot(part["t"], part[f"p8.ring.{qty}"] * scale, color=colour, ls=":", lw=0.9,
                    label=f"{label} ring mean")
    for (label, frame), grey in zip(fem_histories.items(), FEM_GREYS * 10):
        if frame is not None and f"p8.{qty}" in frame:
            part = frame[frame["t"] <= t_max]
            ax.plot(part["t"], part[f"p8.{qty}"] * scale, color=grey, ls="--", lw=1.4,
                    label=label)
    ax.set_title(title)
    ax.set_xlabel("t (µs)")
    ax.set_ylabel(ylabel)
    ax.set_xlim(0.0, t_max)
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    return _save(fig, out)


def p8_figures(sph_histories, fem_histories, out_ur, out_vr, t_max, titles, ring_means=True):
    """Radial displacement (mm) and radial velocity (m/s) of probe p8 to t_max.

    `sph_histories` maps a label to a history: each a solid line, its ring mean (`p8.ring.*`,
    where present and `ring_means`) a thin dotted line of the same colour. `fem_histories`
    maps a label to a mesh history: dashed, black then greys. `titles`: (ur, vr) titles.
    Returns both paths."""
    path_ur = _p8_figure(sph_histories, fem_histories, "ur", CM_TO_MM, out_ur, titles[0],
                         "radial displacement (mm)", t_max, ring_means)
    path_vr = _p8_figure(sph_histories, fem_histories, "vr", CM_PER_US_TO_M_PER_S, out_vr, titles[1],
                         "radial velocity (m/s)", t_max, ring_means)
    return path_ur, path_vr


def fig45_p8(sph_histories, fem_histories, out_ur, out_vr, t_max=10.95):
    """Paper Figs. 4 and 5: p8's radial displacement and velocity (`p8_figures`), SPH at
    each resolution against the FEM meshes (`fem_histories`, finest first, each labelled by
    its mesh), the finest dashed black with the band of its change from the next mesh."""
    return p8_figures(sph_histories, fem_histories, out_ur, out_vr, t_max,
                      ("Fig. 4 — radial displacement of particle 8", "Fig. 5 — radial velocity of particle 8"))


def energy_balance(histories, out):
    """One panel per run, three to a row: each energy.* column over the initial energy.total,
    against t (µs)."""
    items = [(label, frame) for label, frame in histories.items() if frame is not None]
    n = max(len(items), 1)
    ncols = min(n, 3)
    nrows = -(-n // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.6 * ncols, 3.6 * nrows), squeeze=False, sharey=True)
    for ax in axes.ravel()[len(items):]:
        ax.set_visible(False)
    for ax, (label, frame) in zip(axes.ravel(), items):
        columns = [c for c in frame.columns if c.startswith("energy.")]
        e0 = float(frame["energy.total"].iloc[0]) if "energy.total" in frame else 0.0
        if not e0:
            e0 = max((float(frame[c].abs().max()) for c in columns), default=1.0) or 1.0
        for col in columns:
            ax.plot(frame["t"], frame[col] / e0, lw=1.6 if col == "energy.total" else 1.2,
                    color="black" if col == "energy.total" else None,
                    label=col.removeprefix("energy."))
        ax.set_title(label)
        ax.set_xlabel("t (µs)")
        ax.set_xlim(0.0, float(frame["t"].max()))
        ax.grid(alpha=0.3)
        if columns:
            ax.legend(fontsize=8)
    for row in axes:
        row[0].set_ylabel("energy / initial total energy")
    fig.suptitle("Energy balance")
    fig.tight_layout()
    return _save(fig, out)


def phases(history_sph, centres, rate, boundaries, paper_boundaries, out):
    """Fig. 7-like phase plot: radial velocity of the six probes (m/s, left axis), the
    velocity-line crossing rate (crossings per µs, right axis, a step line), the phase
    boundaries found (solid; None entries are skipped) and the paper's (dashed grey)."""
    fig, ax = plt.subplots(figsize=(8, 5.4))
    t_end = float(history_sph["t"].max())
    for probe, colour in zip(PHASE_PROBES, VR_COLOURS):
        col = f"{probe}.vr"
        if col in history_sph:
            ax.plot(history_sph["t"], history_sph[col] * CM_PER_US_TO_M_PER_S, color=colour,
                    lw=1.1, label=probe)
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set_xlabel("t (µs)")
    ax.set_ylabel("radial velocity (m/s)")
    ax.set_xlim(0.0, t_end)
    ax.grid(alpha=0.3)
    twin = ax.twinx()
    handles = []
    if centres is not None and len(centres):
        handles += twin.step(centres, rate, where="mid", color="teal", lw=1.1, alpha=0.8,
                             label="crossing rate")
    twin.set_ylabel("crossings per µs")
    twin.set_ylim(bottom=0.0)
    found = [b for b in (boundaries or []) if b is not None]
    for i, b in enumerate(found):
        line = ax.axvline(b, color="black", ls="-", lw=2.0)
        if i == 0:
            line.set_label("boundaries found")
    for i, b in enumerate(paper_boundaries or []):
        line = ax.axvline(b, color="0.5", ls="--", lw=1.2)
        if i == 0:
            line.set_label("paper boundaries")
    h1, l1 = ax.get_legend_handles_labels()
    ax.legend(h1 + handles, l1 + [h.get_label() for h in handles], fontsize=8, ncol=5,
              loc="upper center", bbox_to_anchor=(0.5, -0.13), frameon=False)
    ax.set_title(f"Flow phases — radial velocity and crossing rate, 0–{t_end:g} µs")
    return _save(fig, out)


def successive_changes(conv):
    """(spacing of the finer level, |f_i − f_{i+1}| / |f_finest|) of each pair of successive
    levels, finest first: what a convergence plot shows without trusting an extrapolate."""
    ref = abs(conv.values[0]) or 1.0
    return [(h, abs(b - a) / ref) for h, a, b in zip(conv.spacings, conv.values, conv.values[1:])]


def convergence(studies, out):
    """Log–log change between successive levels against spacing: one panel per quantity, the
    relative change |f_i − f_{i+1}| / |f_finest| at the finer level's spacing (SPH circles,
    FEM squares), with each method's class and observed order in the legend; a change that
    grows to the left is divergence, one that flips sign is oscillation (the class says
    which). `studies` maps quantity label -> {method: Convergence}."""
    from matplotlib.ticker import NullFormatter

    n = max(len(studies), 1)
    cols = min(n, 2)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(5.5 * cols, 4.0 * rows), squeeze=False)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    for ax, (label, by_method) in zip(axes.flat, studies.items()):
        for method, conv in by_method.items():
            if conv is None:
                continue
            pts = [(h, d) for h, d in successive_changes(conv) if d > 0]
            if not pts:
                continue
            order = "" if conv.order is None else f", order {conv.order:.2f}"
            ax.loglog(*zip(*pts), marker="o" if method == "SPH" else "s", lw=1.2,
                      label=f"{method} ({conv.klass}{order})")
        ax.set_title(label, fontsize=10)
        ax.set_xlabel("spacing of the finer level (cm)")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_ylabel("|f_i − f_i+1| / |f_finest|")
        ax.grid(alpha=0.3, which="both")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.suptitle("Convergence: the change between successive levels against spacing")
    return _save(fig, out)
