"""The report's "three methods" section (design §8): the SPH in 3D, the SPH in r–z and the
r–z FEM side by side, from two studies of one case (reads their study.csv only).

The FEM comes from the first study that has it (the mesh reference, studies/reference.toml,
when the report is given one), each SPH geometry from the first that has it (the report's own
study, then `--other-study`). Each method's levels are its study's default group
(study_section.default_group), labelled by `sph.geometry`. For each method and the study's
first metric: the convergence of its levels and the fitted cost exponent k; what each costs to
meet the curves is judged over every probe and window (comparisons/report/curve_report.py). Then 3D
against r–z at equal spacing: how much of the 3D SPH's difference from the FEM is not the
particle method's, since at one spacing the two SPH share kernel, h factor and dissipation and
differ only by the 3D lattice and the third dimension.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..vv.convergence import convergence, formal_order
from .figures import _save
from .study_section import TOLERANCES, cost_exponent, default_group, load, method_levels

FEM = "r–z FEM"
SPH_3D, SPH_RZ = "3D SPH", "r–z SPH"
EQUAL_SPACING = 1.25     # two levels are "at equal spacing" within this ratio (the families differ by ≤ 10 %)


def geometry_of(row) -> str:
    """The method of one study row: FEM, or the SPH by its `sph.geometry` (3D when absent)."""
    if row["solver"] == "fem":
        return FEM
    return SPH_RZ if str(row.get("sph.geometry", "")) == "axisymmetric" else SPH_3D


def method_groups(study_dirs) -> tuple[dict, list, dict]:
    """({method: its default-group rows}, the metrics, {method: its study's name}). The FEM
    comes from the first study that has it, each SPH geometry from the first that has it."""
    groups, origin, metrics = {}, {}, None
    for study_dir in study_dirs:
        df, meta = load(study_dir)
        metrics = metrics or meta["metrics"]
        group = default_group(df, meta)
        method = group.apply(geometry_of, axis=1) if len(group) else group["solver"]
        for name in (SPH_3D, SPH_RZ, FEM):
            rows = group[method == name]
            if name not in groups and len(rows):
                groups[name], origin[name] = rows, meta["name"]
    return groups, metrics, origin


def _solver(method):
    return "fem" if method == FEM else "sph"


def section(study_dirs, settings, out):
    """Markdown lines and [(figure, caption)] of the three-method comparison."""
    groups, metrics, origin = method_groups(study_dirs)
    metric = metrics[0]
    lines = ["## Three methods: 3D SPH, r–z SPH and r–z FEM", "",
             "The same case and metric from two studies: " + "; ".join(f"{m} from study `{origin[m]}`" for m in groups)
             + ". CPU seconds are those each study recorded (the studies ran apart, on the machine each record "
             "names), so costs compare within a factor of the machines' difference. What the levels cost to meet "
             "the curves within 5 % and 1 % is the Curves section's table \"What the curves cost\", judged over "
             "every probe and window, not at one instant.", ""]
    convs, fits = {}, {}
    for method, rows in groups.items():
        h, v, cpu = method_levels(rows, _solver(method), metric)
        fits[method] = (h, v, cpu, cost_exponent(h, cpu))
        convs[method] = (convergence(list(h), list(v), formal_order(settings, _solver(method)))
                         if len(set(h)) >= 2 else None)
    fem_conv = convs.get(FEM)
    fem_ref = fem_conv.estimate if fem_conv is not None and fem_conv.verified else math.nan
    lines += [f"### Convergence of {metric} and cost growth", "",
              "| method | levels | class, estimate ± U | fitted k (CPU ∝ h^−k) |", "|---|---|---|---|"]
    for method in (SPH_3D, SPH_RZ, FEM):
        if method not in groups:
            lines.append(f"| {method} | no study given has it | | |")
            continue
        h, v, cpu, k = fits[method]
        conv = convs[method]
        klass = "fewer than two spacings" if conv is None else (
            f"{conv.klass}, {conv.estimate:.4g} ± {conv.uncertainty:.2g}" if conv.verified else f"{conv.klass}, not verified")
        lines.append(f"| {method} | {len(h)}: {h.max():.3g}–{h.min():.3g} cm | {klass} | "
                     f"{'—' if k is None else f'{k:.2f}'} |")
    lines += [""] + equal_spacing_lines(groups, metrics, settings) + [""]
    return lines, [_figure(fits, fem_ref, metric, Path(out))]


def equal_spacing_lines(groups, metrics, settings) -> list[str]:
    """3D against r–z SPH at the spacings both studies have (within EQUAL_SPACING)."""
    if SPH_3D not in groups or SPH_RZ not in groups:
        return ["### 3D against r–z SPH at equal spacing", "", "Needs both SPH geometries (`--other-study`)."]
    lines = ["### 3D against r–z SPH at equal spacing", "",
             "At one spacing the two SPH share the kernel, the h factor and the dissipation, and differ by the "
             "3D lattice (its azimuthal discreteness) and the third dimension: the difference 3D − r–z is the part of "
             "the 3D SPH's error that is not the particle method's at that resolution.", "",
             "| metric | 3D spacing (cm) | 3D value | r–z spacing (cm) | r–z value | 3D − r–z, relative to r–z | "
             "3D from FEM est. | r–z from FEM est. |", "|---|---|---|---|---|---|---|---|"]
    for metric in metrics:
        h3, v3, _ = method_levels(groups[SPH_3D], "sph", metric)
        hz, vz, _ = method_levels(groups[SPH_RZ], "sph", metric)
        hf, vf, _ = method_levels(groups[FEM], "fem", metric) if FEM in groups else ([], [], [])
        conv = convergence(list(hf), list(vf), formal_order(settings, "fem")) if len(set(hf)) >= 2 else None
        ref = conv.estimate if conv is not None and conv.verified else math.nan
        for a, va in zip(h3, v3):
            j = int(np.argmin(np.abs(np.log(hz / a)))) if len(hz) else None
            if j is None or max(a / hz[j], hz[j] / a) > EQUAL_SPACING:
                continue
            rel = va / vz[j] - 1.0
            lines.append(f"| {metric} | {a:.4g} | {va:.5g} | {hz[j]:.4g} | {vz[j]:.5g} | {100 * rel:+.2f} % | "
                         + (f"{100 * (va / ref - 1):+.2f} % | {100 * (vz[j] / ref - 1):+.2f} % |"
                            if np.isfinite(ref) else "not verified | not verified |"))
    return lines


def _figure(fits, fem_ref, metric, out):
    """Each run's error against the FEM estimate, against its CPU seconds, one colour per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for method, (h, v, cpu, k) in fits.items():
        if not np.isfinite(fem_ref) or len(v) == 0:
            continue
        err = np.abs(v / fem_ref - 1.0)
        ax.loglog(cpu, np.maximum(err, 1e-6), "o-", label=method + ("" if k is None else f" (k = {k:.2f})"))
    for tol in TOLERANCES:
        ax.axhline(tol, color="0.6", lw=0.5, ls=":")
    ax.set_xlabel("CPU seconds")
    ax.set_ylabel(f"|{metric} / FEM estimate − 1|")
    ax.set_title("three methods: error against cost")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    return (_save(fig, out / "methods_tradeoff.png"), f"Three methods: each level's {metric} error against the "
            "FEM's estimate, against its CPU seconds (the dotted lines are 5 % and 1 %)")
