"""Paper Fig. 6: the liquid's deformation at the snapshot times, from snapshot VTUs.

`cross_sections` draws the figure to read: per time the r–z cross-section of both methods on
one scale (SPH particles right, the FEM mesh mirrored left), each frame at its own extent.
`render_deformation` keeps the 3D rendering as a figure of its own: particles drawn as spheres
with pyvista (VTK, off screen), each frame's camera fitted to its body, with a ruler, coloured
by velocity magnitude (or pressure). Where VTK cannot render (no EGL/OSMesa, a crash in its set-up), the frames
are drawn with matplotlib's 3D scatter instead. A subprocess probe guards the first
attempt, so a VTK crash cannot take this process down.
"""
from __future__ import annotations

import functools
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

SCALARS = {  # name -> (label, function of meshio point_data, colour limits)
    # 0–200 m/s: the spray leaves the sheet's edge at about twice the impact speed.
    "speed": ("|v| (m/s)", lambda d: np.linalg.norm(d["velocity"], axis=1) * 1e4, (0.0, 200.0)),
    "pressure": ("p (GPa)", lambda d: d["pressure"] * 100.0, (-1.0, 1.5)),
}
_PROBE = """
import os, pyvista, vtk
pyvista.OFF_SCREEN = True
p = pyvista.Plotter(off_screen=True, window_size=(64, 64))
p.add_mesh(pyvista.Sphere())
img = p.screenshot(return_img=True)
assert img.std() > 0, "blank image"
print(f"pyvista (VTK {vtk.vtkVersion.GetVTKVersion()}, {p.render_window.GetClassName()})")
p.close()
"""


@functools.lru_cache(maxsize=1)
def probe_pyvista() -> str | None:
    """Renderer name if pyvista renders off screen in a child process, else None (cached)."""
    try:
        out = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True,
                             timeout=120, env=dict(os.environ))
    except (OSError, subprocess.SubprocessError):
        return None
    lines = out.stdout.strip().splitlines()
    return lines[-1] if out.returncode == 0 and lines else None


def _load(snapshots):
    from impact.reading import read_vtu

    frames = []
    for t, path in snapshots:
        mesh = read_vtu(path)
        frames.append((float(t), np.asarray(mesh.points), mesh.point_data))
    return frames


def _bounds(frames):
    lo = np.min([pts.min(axis=0) for _, pts, _ in frames], axis=0)
    hi = np.max([pts.max(axis=0) for _, pts, _ in frames], axis=0)
    reach = max(abs(lo[0]), abs(lo[1]), hi[0], hi[1])
    return reach, max(hi[2], 0.0)


def _save_frame(fig, path):
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def _frame_name(t):
    return f"fig6_t{t:05.1f}us.png"


def _render_pyvista(frames, out_dir, scalar):
    import pyvista

    pyvista.OFF_SCREEN = True
    label, value, clim = SCALARS[scalar]
    data0 = frames[0][2]
    radius = 0.5 * float(np.median(np.cbrt(data0["mass"] / data0["density"])))
    sphere = pyvista.Sphere(radius=radius, theta_resolution=10, phi_resolution=10)
    paths = []
    for t, pts, data in frames:
        # The camera and the wall fitted to this frame's body (a late sheet is ten times the
        # cylinder's width): the ruler gives the scale that changes from frame to frame.
        reach, top = _bounds([(t, pts, data)])
        centre = (0.0, 0.0, 0.35 * top)
        distance = 2.6 * max(reach, top)
        camera = [(0.0, -distance, centre[2] + 0.45 * distance), centre, (0.0, 0.0, 1.0)]
        wall = pyvista.Plane(center=(0, 0, -radius), direction=(0, 0, 1), i_size=2.2 * reach, j_size=2.2 * reach)
        cloud = pyvista.PolyData(pts)
        cloud[label] = value(data)
        glyphs = cloud.glyph(geom=sphere, scale=False, orient=False)
        plotter = pyvista.Plotter(off_screen=True, window_size=(800, 640))
        plotter.set_background("white")
        plotter.add_mesh(wall, color="lightgray")
        plotter.add_mesh(glyphs, scalars=label, cmap="jet", clim=clim, smooth_shading=True,
                         scalar_bar_args={"title": label, "color": "black", "vertical": True})
        plotter.add_text(f"t = {t:g} µs", color="black", font_size=12)
        # A length scale: a ruler along the wall's front edge, in cm, the same in every frame.
        edge = -1.1 * reach
        plotter.add_ruler([-reach, edge, 0.0], [reach, edge, 0.0], title="cm", number_labels=5, label_color="black",
                          tick_color="black", font_size_factor=0.5)
        plotter.camera_position = camera
        path = Path(out_dir) / _frame_name(t)
        plotter.screenshot(str(path))
        plotter.close()
        paths.append(path)
    return paths


def _render_matplotlib(frames, out_dir, scalar):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    label, value, clim = SCALARS[scalar]
    paths = []
    for t, pts, data in frames:
        reach, top = _bounds([(t, pts, data)])       # fitted to this frame's body, as the pyvista frames
        fig = plt.figure(figsize=(6.5, 5.2))
        ax = fig.add_subplot(projection="3d")
        sc = ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], c=value(data), cmap="jet",
                        vmin=clim[0], vmax=clim[1], s=6, depthshade=True)
        ax.set_xlim(-reach, reach)
        ax.set_ylim(-reach, reach)
        ax.set_zlim(0.0, top)
        ax.set_box_aspect((2 * reach, 2 * reach, top))
        ax.view_init(elev=24, azim=-90)
        ax.set_xlabel("x (cm)")
        ax.set_ylabel("y (cm)")
        ax.set_zlabel("z (cm)")
        ax.set_title(f"t = {t:g} µs")
        fig.colorbar(sc, ax=ax, shrink=0.6, label=label)
        path = Path(out_dir) / _frame_name(t)
        paths.append(_save_frame(fig, path))
    return paths


def _load_fem(fem_snapshots):
    """[(t, r-z node coordinates (n, 2), quads (m, 4), point_data)] from FEM snapshot VTUs
    (the meridian plane's columns, impact/reading.py: meridian_axes)."""
    from impact.reading import meridian_axes, read_vtu

    frames = []
    for t, path in fem_snapshots:
        mesh = read_vtu(path)
        axes = list(meridian_axes(mesh.points))
        quads = np.concatenate([np.asarray(b.data) for b in mesh.cells if b.type == "quad"]
                               or [np.zeros((0, 4), dtype=int)])
        eroded = mesh.cell_data.get("eroded")
        data = dict(mesh.point_data)
        # Eroded elements (ALE erosion) by quad, drawn apart from the body.
        data["_eroded"] = (np.concatenate([np.asarray(a) for a in eroded]) > 0 if eroded
                           else np.zeros(len(quads), dtype=bool))
        frames.append((float(t), np.asarray(mesh.points)[:, axes], quads, data))
    return frames


def _strip(paths, times, out):
    """The 3D frames side by side, titled (a) t = 0 µs, (b) …, as the paper's Fig. 6."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(paths), figsize=(3.2 * len(paths), 3.2), squeeze=False)
    for i, (ax, path, t) in enumerate(zip(axes[0], paths, times)):
        ax.imshow(plt.imread(path))
        ax.set_title(f"({chr(ord('a') + i)}) t = {t:g} µs")
        ax.axis("off")
    fig.suptitle("Fig. 6 in 3D — the liquid cylinder on the wall, each frame at its own scale (its ruler, cm)")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return Path(out)


def render_deformation(snapshots, out_dir, renderer=None, scalar="speed"):
    """The 3D rendering of Fig. 6 from [(t, vtu_path), ...]: one PNG per time plus
    fig6_deformation.png. Returns (paths, renderer_name): the frames, the strip last.
    `renderer` is "auto" or None (pyvista, else matplotlib) or "matplotlib".
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    frames = _load(snapshots)
    if not frames:
        return [], "none"
    renderer = renderer or "auto"
    name = probe_pyvista() if renderer == "auto" else None
    paths = None
    if name is not None:
        try:
            paths = _render_pyvista(frames, out_dir, scalar)
        except Exception as exc:  # any VTK failure: fall back below
            print(f"comparisons: pyvista rendering failed ({exc}); using matplotlib",
                  file=sys.stderr)
    if paths is None:
        name = "matplotlib"
        paths = _render_matplotlib(frames, out_dir, scalar)
    strip = _strip(paths, [t for t, _, _ in frames], out_dir / "fig6_deformation.png")
    return paths + [strip], name


def _nice_length(span):
    """A scale bar's length: the largest of 1, 2, 5 × 10^k cm not over a fifth of `span`."""
    target = span / 5.0
    power = 10.0 ** np.floor(np.log10(target))
    return max(k * power for k in (1.0, 2.0, 5.0) if k * power <= target)


def _sph_section(frame):
    """(r, z, speed or pressure data) of an SPH snapshot's particles: r = √(x² + y²) (a 3D
    particle's distance from the axis; an r–z snapshot's points are (r, 0, z))."""
    t, pts, data = frame
    return np.hypot(pts[:, 0], pts[:, 1]), pts[:, 2], data


def cross_sections(sph_snapshots, fem_snapshots, out, t_ref=None, scalar="speed", fem_name="FEM"):
    """Fig. 6 for reading (design §6, "Fig. 6"): one r–z cross-section per SPH snapshot time,
    the SPH particles at (r, z) on the right and the FEM mesh at that time mirrored to −r on the
    left (live elements filled by the node mean of `scalar`, eroded ones grey), one colour map
    for both, equal aspect, each frame zoomed to that time's extent of both bodies, with a
    length scale. A FEM frame later than `t_ref` (the mesh reference's horizon) is marked a
    sample; a time with no FEM snapshot says so.

    Returns (path, panels): panels one dict per frame with t, the extent drawn (r_extent,
    z_extent, cm), the FEM frame's time (or None) and whether it is a sample."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection
    from matplotlib.colors import Normalize
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    label, value, clim = SCALARS[scalar]
    norm = Normalize(*clim)
    frames = _load(sph_snapshots)
    fem_frames = _load_fem(fem_snapshots) if fem_snapshots else []
    panels, extents, matched = [], [], []     # matched: each frame's FEM frame, or None
    for frame in frames:
        t = frame[0]
        r, z, _ = _sph_section(frame)
        fem = min(fem_frames, key=lambda f: abs(f[0] - t), default=None)
        fem = fem if fem is not None and abs(fem[0] - t) <= 1e-3 else None
        r_extent, z_extent = float(r.max(initial=0.0)), float(z.max(initial=0.0))
        if fem is not None:
            r_extent = max(r_extent, float(np.abs(fem[1][:, 0]).max()))
            z_extent = max(z_extent, float(fem[1][:, 1].max()))
        r_extent, z_extent = 1.05 * r_extent, 1.08 * z_extent
        extents.append((r_extent, z_extent))
        matched.append(fem)
        panels.append({"t": t, "r_extent": r_extent, "z_extent": z_extent,
                       "fem_t": None if fem is None else fem[0],
                       "sample": fem is not None and t_ref is not None and fem[0] > t_ref})
    # One row per frame, its height the frame's own aspect, within 0.12 (a flat late sheet stays
    # legible) and 0.6 (the standing cylinder is drawn narrower, not taller).
    ratios = [min(max(z / (2 * r), 0.12), 0.6) for r, z in extents]
    width = 11.0
    fig, axes = plt.subplots(len(frames), 1, figsize=(width, width * sum(ratios) + 0.6 * len(frames)),
                             gridspec_kw={"height_ratios": ratios}, squeeze=False, layout="constrained")
    for ax, (r_extent, z_extent) in zip(axes[:, 0], extents):
        ax.set_xlim(-r_extent, r_extent)
        ax.set_ylim(-0.04 * z_extent, z_extent)
        ax.set_aspect("equal")
        ax.set_anchor("C")
    fig.canvas.draw()          # the axes' drawn widths, for the particles' marker size below
    data0 = frames[0][2]
    # The particle spacing: √A in r–z (a snapshot with areas), ∛(m/ρ) in 3D.
    spacing = (float(np.median(np.sqrt(data0["area"]))) if "area" in data0 else
               float(np.median(np.cbrt(data0["mass"] / data0["density"]))) if "mass" in data0 else 0.0)
    for i, (ax, frame, panel, fem) in enumerate(zip(axes[:, 0], frames, panels, matched)):
        t = panel["t"]
        r, z, data = _sph_section(frame)
        r_extent, z_extent = panel["r_extent"], panel["z_extent"]
        if fem is not None:
            _, rz, quads, fdata = fem
            eroded = fdata["_eroded"]
            mirrored = rz * np.array([-1.0, 1.0])
            live = PolyCollection(mirrored[quads[~eroded]], edgecolors="0.2", linewidths=0.1, cmap="jet", norm=norm)
            if all(k in fdata for k in ("velocity", "pressure")):
                live.set_array(value(fdata)[quads[~eroded]].mean(axis=1))
            else:
                live.set_facecolor("lightsteelblue")
            ax.add_collection(live)
            if eroded.any():
                ax.add_collection(PolyCollection(mirrored[quads[eroded]], facecolors="0.8", edgecolors="0.6",
                                                 linewidths=0.1))
        # A marker 0.7 of a particle spacing across, in points, from the axes' drawn width.
        points_per_cm = ax.get_window_extent().width * 72.0 / fig.dpi / (2 * r_extent)
        size = max((0.7 * spacing * points_per_cm) ** 2, 0.3) if spacing > 0 else 2.0
        ax.scatter(r, z, c=value(data), cmap="jet", norm=norm, s=size, linewidths=0)
        ax.axhline(0.0, color="0.3", lw=1.2)
        ax.axvline(0.0, color="0.5", lw=0.5, ls=":")
        ax.set_yticks([])
        ax.tick_params(labelsize=7)
        length = _nice_length(2 * r_extent)
        ax.add_artist(AnchoredSizeBar(ax.transData, length, f"{length:g} cm", "upper right", frameon=False,
                                      size_vertical=0.012 * z_extent, fontproperties={"size": 7}))
        if fem is None:
            left = f"no {fem_name} snapshot at this time"
        else:
            left = f"{fem_name} (mirrored), {'a sample: after the horizon' if panel['sample'] else 'the reference'}"
        ax.set_title(f"({chr(ord('a') + i)}) t = {t:g} µs — left: {left}; right: SPH particles (r, z)", fontsize=8,
                     loc="left")
    axes[-1, 0].set_xlabel("r (cm): FEM at −r, SPH at +r", fontsize=8)
    fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap="jet"), ax=axes[:, 0].tolist(), shrink=0.5, label=label)
    fig.suptitle("Fig. 6 — the cross-section r–z at the snapshot times, each frame at its own extent, equal aspect"
                 + (f" (mesh reference horizon t_ref = {t_ref:.3g} µs)" if t_ref is not None else ""), fontsize=9)
    fig.savefig(out, dpi=130, bbox_inches="tight")
    plt.close(fig)
    return Path(out), panels
