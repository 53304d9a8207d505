"""Paper Fig. 6: the liquid's deformation at the snapshot times, from SPH snapshot VTUs.

Particles are drawn as spheres with pyvista (VTK, off screen), all frames with the same
camera and bounds so the spreading on the wall is visible, coloured by velocity magnitude
(or pressure). Where VTK cannot render (no EGL/OSMesa, a crash in its set-up), the frames
are drawn with matplotlib's 3D scatter instead. A subprocess probe guards the first
attempt, so a VTK crash cannot take this process down. FEM snapshots (r-z quad meshes),
where given, are drawn with matplotlib as the mirrored section, under the SPH frames.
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
    reach, top = _bounds(frames)
    data0 = frames[0][2]
    radius = 0.5 * float(np.median(np.cbrt(data0["mass"] / data0["density"])))
    sphere = pyvista.Sphere(radius=radius, theta_resolution=10, phi_resolution=10)
    centre = (0.0, 0.0, 0.35 * top)
    distance = 2.6 * max(reach, top)
    camera = [(0.0, -distance, centre[2] + 0.45 * distance), centre, (0.0, 0.0, 1.0)]
    wall = pyvista.Plane(center=(0, 0, -radius), direction=(0, 0, 1),
                         i_size=2.2 * reach, j_size=2.2 * reach)
    paths = []
    for t, pts, data in frames:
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
    reach, top = _bounds(frames)
    paths = []
    for t, pts, data in frames:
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


def _fem_frame_name(t):
    return f"fig6_fem_t{t:05.1f}us.png"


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


def _render_fem(fem_frames, out_dir, scalar, reach, top, sph_frames=()):
    """The FEM r-z mesh at each time, mirrored to negative r (the body's section), with
    element edges drawn and elements filled by the node-mean of `scalar`; all frames on the
    same axes limits (reach in r, top in z) and equal aspect. Where an SPH snapshot has the
    same time, its particles' (r, z) are drawn over the right half, on the same scale, so
    the two shapes compare by eye."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    label, value, clim = SCALARS[scalar]
    paths = []
    for t, rz, quads, data in fem_frames:
        fig, ax = plt.subplots(figsize=(6.5, 4.2))
        nodal = value(data) if all(k in data for k in ("velocity", "pressure")) else None
        eroded = data["_eroded"]
        live = quads[~eroded]
        for sign in (1.0, -1.0):
            polys = rz[live] * np.array([sign, 1.0])
            coll = PolyCollection(polys, edgecolors="black", linewidths=0.15, cmap="jet")
            if nodal is not None:
                coll.set_array(nodal[live].mean(axis=1))
                coll.set_clim(*clim)
            else:
                coll.set_facecolor("lightsteelblue")
            ax.add_collection(coll)
            if eroded.any():
                ax.add_collection(PolyCollection(rz[quads[eroded]] * np.array([sign, 1.0]), facecolors="0.8",
                                                 edgecolors="0.6", linewidths=0.15,
                                                 label="eroded elements" if sign > 0 else None))
        ax.axhline(0.0, color="0.4", lw=1.5)
        ax.axvline(0.0, color="0.5", lw=0.5, ls=":")
        sph_here = [pts for ts, pts, _ in sph_frames if abs(ts - t) <= 1e-6]
        if sph_here:
            pts = sph_here[0]
            ax.scatter(np.hypot(pts[:, 0], pts[:, 1]), pts[:, 2], s=0.6, c="black", alpha=0.5, linewidths=0,
                       label="SPH particles (r, z)")
        if sph_here or eroded.any():
            ax.legend(loc="upper right", fontsize=7, markerscale=8)
        ax.set_xlim(-1.05 * reach, 1.05 * reach)
        ax.set_ylim(-0.03 * top, 1.05 * top)
        ax.set_aspect("equal")
        ax.set_xlabel("r (cm), mirrored")
        ax.set_ylabel("z (cm)")
        ax.set_title(f"FEM{' (ALE, eroding)' if eroded.any() else ''} t = {t:g} µs"
                     + (" with the SPH particles" if sph_here else ""))
        if nodal is not None:
            fig.colorbar(coll, ax=ax, shrink=0.8, label=label)
        path = Path(out_dir) / _fem_frame_name(t)
        paths.append(_save_frame(fig, path))
    return paths


def _strip(paths, times, out, fem_rows=None):
    """The frames side by side, titled (a) t = 0 µs, (b) …, as the paper's Fig. 6; with
    `fem_rows` (one FEM PNG path or None per frame) a second row shows the FEM mesh under
    each SPH frame, or an empty panel where the FEM mesh no longer exists."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = 1 if fem_rows is None else 2
    fig, axes = plt.subplots(rows, len(paths), figsize=(3.2 * len(paths), 3.2 * rows),
                             squeeze=False)
    for i, (ax, path, t) in enumerate(zip(axes[0], paths, times)):
        ax.imshow(plt.imread(path))
        ax.set_title(f"({chr(ord('a') + i)}) t = {t:g} µs")
        ax.axis("off")
    if fem_rows is not None:
        for ax, fem_path in zip(axes[1], fem_rows):
            ax.axis("off")
            if fem_path is not None:
                ax.imshow(plt.imread(fem_path))
            else:
                ax.text(0.5, 0.5, "FEM mesh no longer valid", ha="center", va="center",
                        transform=ax.transAxes, fontsize=10, color="0.35")
                ax.add_patch(plt.Rectangle((0.04, 0.1), 0.92, 0.8, transform=ax.transAxes,
                                           fill=False, ec="0.7", ls="--"))
    fig.suptitle("Fig. 6 — deformation of the liquid cylinder on the wall"
                 + ("" if fem_rows is None else " (top SPH, bottom FEM)"))
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return Path(out)


def render_deformation(snapshots, out_dir, fem_snapshots=None, renderer=None, scalar="speed"):
    """Paper Fig. 6 from [(t, vtu_path), ...]: one PNG per time plus fig6_deformation.png.

    With `fem_snapshots` ([(t, vtu_path), ...] of r-z quad meshes) each FEM time also gets
    fig6_fem_t…us.png, and the strip gets a second row: under each SPH frame the FEM mesh
    at that time (times equal within 1e-6), else an empty "FEM mesh no longer valid" panel.
    Returns (paths, renderer_name): SPH frames, then FEM frames, the strip last.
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
    times = [t for t, _, _ in frames]
    fem_paths, fem_rows = [], None
    if fem_snapshots:
        fem_frames = _load_fem(fem_snapshots)
        reach, top = _bounds(frames)
        for _, rz, _, _ in fem_frames:
            reach = max(reach, float(np.abs(rz[:, 0]).max()))
            top = max(top, float(rz[:, 1].max()))
        fem_paths = _render_fem(fem_frames, out_dir, scalar, reach, top, frames)
        fem_rows = []
        for t in times:
            match = [p for (tf, _, _, _), p in zip(fem_frames, fem_paths) if abs(tf - t) <= 1e-6]
            fem_rows.append(match[0] if match else None)
    strip = _strip(paths, times, out_dir / "fig6_deformation.png", fem_rows)
    return paths + fem_paths + [strip], name
