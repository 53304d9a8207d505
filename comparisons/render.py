"""Paper Fig. 6: the liquid's deformation at the snapshot times, from SPH snapshot VTUs.

Particles are drawn as spheres with pyvista (VTK, off screen), all frames with the same
camera and bounds so the spreading on the wall is visible, coloured by velocity magnitude
(or pressure). Where VTK cannot render (no EGL/OSMesa, a crash in its set-up), the frames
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
    "speed": ("|v| (m/s)", lambda d: np.linalg.norm(d["velocity"], axis=1) * 1e4, (0.0, 100.0)),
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
    import meshio

    frames = []
    for t, path in snapshots:
        mesh = meshio.read(path)
        frames.append((float(t), np.asarray(mesh.points), mesh.point_data))
    return frames


def _bounds(frames):
    lo = np.min([pts.min(axis=0) for _, pts, _ in frames], axis=0)
    hi = np.max([pts.max(axis=0) for _, pts, _ in frames], axis=0)
    reach = max(abs(lo[0]), abs(lo[1]), hi[0], hi[1])
    return reach, max(hi[2], 0.0)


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
        fig.savefig(path, dpi=120, bbox_inches="tight")
        plt.close(fig)
        paths.append(path)
    return paths


def _strip(paths, times, out):
    """The frames side by side, titled (a) t = 0 µs, (b) …, as the paper's Fig. 6."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(paths), figsize=(3.2 * len(paths), 3.2), squeeze=False)
    for i, (ax, path, t) in enumerate(zip(axes[0], paths, times)):
        ax.imshow(plt.imread(path))
        ax.set_title(f"({chr(ord('a') + i)}) t = {t:g} µs")
        ax.axis("off")
    fig.suptitle("Fig. 6 — deformation of the liquid cylinder on the wall")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return Path(out)


def render_deformation(snapshots, out_dir, scalar="speed", renderer="auto"):
    """Paper Fig. 6 from [(t, vtu_path), ...]: one PNG per time plus fig6_deformation.png.

    Returns (paths, renderer_name); the strip is the last path. `renderer` is "auto"
    (pyvista, else matplotlib) or "matplotlib".
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    frames = _load(snapshots)
    if not frames:
        return [], "none"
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
