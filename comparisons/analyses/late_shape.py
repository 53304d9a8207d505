"""The late-shape audit (design §6, "The late shape"): which method's late shape is right.

Read from records only, for either method:
- the body's axial momentum P_z at every snapshot, against the wall's impulse: the wall is
  the only external force, so P_z(t) = P_z(0) + ∫0^t wall.force dt (P_z(0) = −m·u0);
- its centre of mass against the same impulse: z_cm(t) = z_cm(0) + ∫0^t P_z/m dt, a check of
  the mass distribution (the shape) that needs no reference solution;
- the top of the axis column (its height and axial velocity) and the mass above the initial
  height, at every snapshot;
- the energy ledger, term by term, relative to the initial total.

The snapshots' P_z is Σ m v_z over the SPH's particles, and for the FEM Σ over live elements
of ρ·2πr̄A times the mean of the corner velocities: the element's mass spread equally on its
corners, not the scheme's lumped masses, so it differs from the scheme's momentum by a
fraction of a per cent (measured in the README).

    python -m comparisons.analyses.late_shape --sph DIR ... --fem DIR ... [--out DIR]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from impact.reading import read_history, read_snapshots, read_summary


def wall_impulse(history):
    """(t, ∫0^t wall.force dt) by the trapezoid on the history's rows, and its bound: the
    trapezoid's error on a row interval is at most the interval times half the force's
    variation over it, so over the run at most ½·max Δt_row·Σ|ΔF|."""
    t = history["t"].to_numpy()
    force = history["wall.force"].to_numpy()
    impulse = np.concatenate([[0.0], np.cumsum(0.5 * (force[1:] + force[:-1]) * np.diff(t))])
    bound = 0.5 * float(np.diff(t).max(initial=0.0)) * float(np.abs(np.diff(force)).sum())
    return t, impulse, bound


def body_state(vtu, method: str, geometry: str) -> dict:
    """Mass, P_z, z_cm, the top of the axis column (z, v_z) and the mass above the initial
    top height (filled in by `audit`) of one snapshot."""
    from impact.reading import meridian_axes, read_vtu

    mesh = read_vtu(vtu)
    x, v = mesh.points, mesh.point_data["velocity"]
    ir, iz = meridian_axes(x) if (method == "fem" or geometry == "axisymmetric") else (0, 2)
    if method == "sph":
        m, h = mesh.point_data["mass"], mesh.point_data["h"]
        if geometry == "axisymmetric":    # r–z snapshots: the meridian plane (impact/reading.py)
            r, z, vz = x[:, ir], x[:, iz], v[:, iz]
        else:
            r, z, vz = np.hypot(x[:, 0], x[:, 1]), x[:, 2], v[:, 2]
        on_axis = r < 0.5 * float(np.median(h))     # the particles of the axis column
        top = int(np.argmax(np.where(on_axis, z, -np.inf)))
        return {"mass": float(m.sum()), "P_z": float((m * vz).sum()), "z_cm": float((m * z).sum() / m.sum()),
                "top_z": float(z[top]), "top_vz": float(vz[top]), "z": z, "m": m}
    cells = next(c for c in mesh.cells if c.type.startswith("quad")).data
    live = mesh.cell_data["eroded"][0] <= 0 if "eroded" in mesh.cell_data else np.ones(len(cells), bool)
    cells = cells[live]
    rho = mesh.cell_data["density"][0][live]
    r, z = x[cells][:, :, ir], x[cells][:, :, iz]
    area = 0.5 * np.abs((r * np.roll(z, -1, axis=1)).sum(1) - (z * np.roll(r, -1, axis=1)).sum(1))
    m = rho * 2.0 * np.pi * r.mean(axis=1) * area
    vz = v[cells][:, :, iz].mean(axis=1)
    nodes = np.unique(cells.ravel())
    axis = nodes[np.abs(x[nodes, ir]) < 1e-12]
    top = axis[int(np.argmax(x[axis, iz]))]
    return {"mass": float(m.sum()), "P_z": float((m * vz).sum()), "z_cm": float((m * z.mean(axis=1)).sum() / m.sum()),
            "top_z": float(x[top, iz]), "top_vz": float(v[top, iz]), "z": z.mean(axis=1), "m": m}


def audit(record, method: str) -> dict:
    """Every snapshot's state beside what the wall's impulse says it must be, and the ledger."""
    summary = read_summary(record)
    values = summary["resolved_case"]["values"]
    geometry = values.get("sph.geometry", "3d") if method == "sph" else "axisymmetric"
    history = read_history(record)
    t, impulse, bound = wall_impulse(history)
    rows = []
    first = None
    for ts, vtu in sorted(read_snapshots(record)):
        s = body_state(vtu, method, geometry)
        if first is None:
            first = s
            # z_cm predicted from the impulse: dz_cm/dt = P_z/m, with P_z = P_z(0) + I(t).
            vz_cm = (s["P_z"] + impulse) / s["mass"]
            z_pred = s["z_cm"] + np.concatenate([[0.0], np.cumsum(0.5 * (vz_cm[1:] + vz_cm[:-1]) * np.diff(t))])
            height0 = float(np.max(s["z"]))
            # z_cm's bound: the impulse's bound carried through ∫dt/m, and the same
            # trapezoid bound on the integral of the centre's velocity.
            z_bound = bound / s["mass"] * float(t[-1] - t[0]) + \
                0.5 * float(np.diff(t).max(initial=0.0)) * float(np.abs(np.diff(vz_cm)).sum()) * float(t[-1] - t[0])
        p_pred = first["P_z"] + float(np.interp(ts, t, impulse))
        rows.append({"t": ts, "mass": s["mass"] / first["mass"], "P_z": s["P_z"], "P_z_from_impulse": p_pred,
                     "momentum_residual": (s["P_z"] - p_pred) / abs(first["P_z"]),
                     "z_cm": s["z_cm"], "z_cm_from_impulse": float(np.interp(ts, t, z_pred)),
                     "top_z": s["top_z"], "top_vz": s["top_vz"],
                     "mass_above_start": float(s["m"][s["z"] > height0].sum() / first["mass"])})
    last, start = history.iloc[-1], history.iloc[0]
    ledger = {k: float(last[k]) / float(start["energy.total"]) for k in history.columns if k.startswith("energy.")}
    return {"label": label_of(summary, method), "status": summary["status"], "rows": rows,
            "impulse_bound": bound / abs(first["P_z"]) if first else None, "z_cm_bound": z_bound if first else None,
            "ledger": ledger,
            "spacing": spacing_label(summary, method)}


def label_of(summary, method) -> str:
    values = summary["resolved_case"]["values"]
    if method == "sph":
        geometry = "r–z" if values.get("sph.geometry") == "axisymmetric" else "3D"
        return f"SPH {geometry} {values.get('sph.layout')} res {values.get('sph.resolution')}"
    return f"FEM {values.get('fem.mode')} {values.get('fem.element_size')} cm"


def spacing_label(summary, method) -> str:
    return f"{summary.get('spacing', summary.get('h0', float('nan'))):.4g}" if method == "sph" else \
        f"{summary['resolved_case']['values'].get('fem.element_size')}"


def table(audits) -> list[str]:
    """Markdown: per record and snapshot, P_z against the impulse, z_cm against it, the top
    of the axis column and the mass above the initial top."""
    lines = ["| run | t (µs) | P_z / (m·u0) | from ∫F dt | residual | z_cm (cm) | from ∫P_z/m dt | top of the axis (cm) | its v_z (m/s) | mass above H |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for a in audits:
        mu0 = abs(a["rows"][0]["P_z"])
        for r in a["rows"]:
            lines.append(f"| {a['label']} | {r['t']:.3g} | {r['P_z'] / mu0:+.4f} | {r['P_z_from_impulse'] / mu0:+.4f} | "
                         f"{r['momentum_residual']:+.4f} | {r['z_cm']:.4f} | {r['z_cm_from_impulse']:.4f} | "
                         f"{r['top_z']:.4f} | {1e4 * r['top_vz']:+.1f} | {r['mass_above_start']:.2e} |")
    return lines


def final_table(audits) -> list[str]:
    """Markdown: the last snapshot of each record, for a resolution sequence."""
    lines = ["| run | spacing (cm) | t (µs) | top of the axis (cm) | its v_z (m/s) | mass above H | z_cm (cm) | P_z residual |",
             "|---|---|---|---|---|---|---|---|"]
    for a in audits:
        r = a["rows"][-1]
        lines.append(f"| {a['label']} | {a['spacing']} | {r['t']:.4g} | {r['top_z']:.4f} | {1e4 * r['top_vz']:+.1f} | "
                     f"{r['mass_above_start']:.2e} | {r['z_cm']:.4f} | {r['momentum_residual']:+.4f} |")
    return lines


def ledger_table(audits) -> list[str]:
    terms = sorted({k for a in audits for k in a["ledger"]}, key=lambda k: (k == "energy.total", k))
    lines = ["| run | status | " + " | ".join(k.split(".", 1)[1] for k in terms) + " |",
             "|---|---|" + "---|" * len(terms)]
    for a in audits:
        lines.append(f"| {a['label']} | {a['status']} | " +
                     " | ".join(f"{a['ledger'][k]:.4f}" if k in a["ledger"] else "—" for k in terms) + " |")
    return lines


def figure(audits, path):
    """The top of the axis column and P_z against time, every record."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_top, ax_p) = plt.subplots(1, 2, figsize=(11, 4))
    for a in audits:
        t = [r["t"] for r in a["rows"]]
        style = "-" if a["label"].startswith("SPH") else "--"
        ax_top.plot(t, [r["top_z"] for r in a["rows"]], style, marker="o", label=a["label"])
        mu0 = abs(a["rows"][0]["P_z"])
        ax_p.plot(t, [r["P_z"] / mu0 for r in a["rows"]], style, marker="o", label=a["label"])
    ax_top.set_xlabel("t (µs)"), ax_top.set_ylabel("top of the axis column (cm)")
    ax_p.set_xlabel("t (µs)"), ax_p.set_ylabel("axial momentum / (m·u0)")
    ax_top.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None, prog="python -m comparisons.analyses.late_shape") -> int:
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    ap.add_argument("--sph", action="append", default=[], help="an SPH record")
    ap.add_argument("--fem", action="append", default=[], help="a FEM record")
    ap.add_argument("--out", help="a directory for tables.md and late_shape.png")
    ap.add_argument("--final-only", action="store_true", help="one row per record: its last snapshot")
    args = ap.parse_args(argv)
    audits = [audit(d, "sph") for d in args.sph] + [audit(d, "fem") for d in args.fem]
    if args.final_only:
        text = "\n".join(final_table(audits)) + "\n"
    else:
        text = "\n".join(["## Axial momentum, centre of mass and the top of the axis", ""] + table(audits) +
                         ["", "## Energy ledger at the end (relative to the initial total)", ""] +
                         ledger_table(audits)) + "\n"
    print(text)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "tables.md").write_text(text)
        figure(audits, out / "late_shape.png")
        from ..report.markdown import write_page

        write_page(out, text.split("\n") + ["![the late shape](late_shape.png)", ""], "The late shape")
    return 0


if __name__ == "__main__":
    sys.exit(main())
