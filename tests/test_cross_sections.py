"""Fig. 6 for reading (comparisons/report/render.py: cross_sections, design §6 "Fig. 6"): both
methods' r–z cross-sections on one scale, each frame at its own time's extent, the mesh frame
after the horizon marked a sample, a time without a mesh frame said so."""
from __future__ import annotations

import matplotlib.image
import meshio
import numpy as np
import pytest

from comparisons.report.render import _nice_length, cross_sections


def _sph_vtu(path, radius, height, n=400, seed=0):
    """Particles of a 3D body of radius `radius` and height `height` (points (x, y, z))."""
    rng = np.random.default_rng(seed)
    r = radius * np.sqrt(rng.random(n))
    phi = 2 * np.pi * rng.random(n)
    pts = np.column_stack([r * np.cos(phi), r * np.sin(phi), height * rng.random(n)])
    data = {"velocity": 0.01 * rng.standard_normal((n, 3)), "pressure": np.zeros(n), "mass": np.full(n, 1e-5),
            "density": np.full(n, 2.5)}
    meshio.write(path, meshio.Mesh(pts, [("vertex", np.arange(n).reshape(-1, 1))], point_data=data))
    return path


def _fem_vtu(path, radius, height, eroded_last=False):
    """A 4 × 3 quad mesh of the meridian [0, radius] × [0, height], points (r, 0, z)."""
    rs, zs = np.linspace(0.0, radius, 5), np.linspace(0.0, height, 4)
    pts = np.array([[r, 0.0, z] for z in zs for r in rs])
    quads = np.array([[j * 5 + i, j * 5 + i + 1, (j + 1) * 5 + i + 1, (j + 1) * 5 + i]
                      for j in range(3) for i in range(4)])
    eroded = np.zeros(len(quads))
    if eroded_last:
        eroded[-1] = 1.0
    data = {"velocity": np.zeros((len(pts), 3)), "pressure": np.zeros(len(pts))}
    meshio.write(path, meshio.Mesh(pts, [("quad", quads)], point_data=data, cell_data={"eroded": [eroded]}))
    return path


def test_each_frame_fits_both_bodies_at_its_time_and_marks_the_sample(tmp_path):
    """Three times: the cylinder (SPH and mesh alike), a sheet where the mesh reaches further
    than the particles, and a time with no mesh snapshot. Each frame's extent holds both bodies
    with the declared margin (5 % in r, 8 % in z: nothing drawn is cut, and nothing is zoomed out
    to another time's size); the mesh frame after t_ref is a sample, the one before is not."""
    sph = [(0.0, _sph_vtu(tmp_path / "s0.vtu", 0.24, 0.75)), (30.0, _sph_vtu(tmp_path / "s30.vtu", 1.0, 0.3)),
           (90.0, _sph_vtu(tmp_path / "s90.vtu", 2.0, 0.1))]
    fem = [(0.0, _fem_vtu(tmp_path / "f0.vtu", 0.24, 0.75)),
           (30.0, _fem_vtu(tmp_path / "f30.vtu", 1.3, 0.25, eroded_last=True))]
    path, panels = cross_sections(sph, fem, tmp_path / "fig6.png", t_ref=25.5, fem_name="ALE")
    assert path.is_file() and matplotlib.image.imread(path).std() > 0     # a drawn figure, not a blank
    assert [p["t"] for p in panels] == [0.0, 30.0, 90.0]
    assert [p["fem_t"] for p in panels] == [0.0, 30.0, None]
    assert [p["sample"] for p in panels] == [False, True, False]
    # Frame (b): the mesh's 1.3 cm, not the particles' ≤ 1.0 cm, sets r; the particles' z (≤ 0.3) sets z.
    assert panels[1]["r_extent"] == pytest.approx(1.05 * 1.3)
    sph_z = max(meshio.read(tmp_path / "s30.vtu").points[:, 2])
    assert panels[1]["z_extent"] == pytest.approx(1.08 * sph_z)
    # Frame (a) is the cylinder's own size, not the sheet's: each frame at its own extent.
    assert panels[0]["r_extent"] == pytest.approx(1.05 * 0.24, rel=1e-12)
    assert panels[2]["r_extent"] > 1.9 * 1.05


@pytest.mark.parametrize("span, expected", [(0.5, 0.1), (2.4, 0.2), (5.0, 1.0), (0.26, 0.05)])
def test_the_length_scale_is_a_round_length_of_at_most_a_fifth_of_the_frame(span, expected):
    assert _nice_length(span) == pytest.approx(expected)
