"""The paper's history figures (Figs. 2, 3 and 7) drawn from run-record histories.

Each function takes already-loaded history DataFrames (impact.records.read_history) and an
output path, writes one PNG and returns its path. SPH curves are solid; when a FEM history
is given its curves are dashed in the same colours (FEM records use the same column names).
Record units: t in µs, p in Mbar (×100 → GPa), vr in cm/µs (×1e4 → m/s).
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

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


def _finish(fig, ax, out, title, ylabel, with_fem, t_range):
    ax.set_title(title)
    ax.set_xlabel("t (µs)")
    ax.set_ylabel(ylabel)
    ax.set_xlim(*t_range)
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.grid(alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    if with_fem:
        handles += [Line2D([], [], color="0.3", ls="-"), Line2D([], [], color="0.3", ls="--")]
        labels += ["SPH", "FEM"]
    if handles:
        ax.legend(handles, labels, fontsize=8, ncol=2 if len(handles) > 6 else 1)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=DPI)
    plt.close(fig)
    return out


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


def fig7_radial_velocity_long(history_sph, out):
    """Paper Fig. 7: radial velocity of the same six probes over the whole run (to 90 µs)."""
    t_end = float(history_sph["t"].max())
    return _radial_velocity([(history_sph, "-")], out,
                            f"Fig. 7 — radial velocity, 0–{t_end:g} µs", (0.0, t_end))
