"""Initial particles: the paper's model, Voronoi masses, probes (design §1, §4)."""
import math

import numpy as np
import pytest

from impact.case import CaseError, load_case
from sph.layout import build_layout, voronoi_areas

from .conftest import PAPER


def test_paper_layout_has_1472_particles_on_the_spec_rings(paper_case):
    lay = build_layout(paper_case)
    assert lay.n == 1472
    r = np.hypot(lay.position[:, 0], lay.position[:, 1])
    z = lay.position[:, 2]
    dz = 0.75 / 16
    # 16 layers centred at (k − ½)ΔH; each holds 1 + 6 + 12 + 18 + 24 + 31 = 92 particles
    # on rings at the radii of design §1 (positions are set exactly, so compare to round-off).
    assert np.allclose(np.unique(np.round(z, 12)), (np.arange(16) + 0.5) * dz, atol=1e-12)
    radii, counts = np.unique(np.round(r[lay.layer == 0], 12), return_counts=True)
    assert np.allclose(radii, [0, 0.05, 0.095, 0.14, 0.185, 0.23], atol=1e-12)
    assert counts.tolist() == [1, 6, 12, 18, 24, 31]


@pytest.mark.parametrize("layout,resolution", [("paper", 1), ("paper", 2), ("rings", 1), ("lattice", 1), ("lattice", 2)])
def test_voronoi_masses_sum_to_the_cylinder_mass(paper_case, layout, resolution):
    case = load_case(PAPER, {"sph.layout": layout, "sph.resolution": resolution})
    lay = build_layout(case)
    exact = 2.5 * math.pi * 0.24**2 * 0.75  # ρ0πR²H = 0.339292 g (design §7)
    # design §4: relative error < 1e-4. The cells tile the disk; the boundary is a polygon
    # of 4096 sides scaled to the disk's area, so the sum is exact to round-off.
    assert lay.mass.sum() == pytest.approx(exact, rel=1e-4)
    assert (lay.mass > 0).all()
    assert exact == pytest.approx(0.339292, rel=1e-6)


def test_voronoi_cells_of_a_regular_ring_are_equal_sectors():
    # Centre + one ring of n: by symmetry the ring cells are equal and the centre cell is the
    # regular n-gon inscribed at half the ring radius; the total is the disk.
    n, rr, R = 6, 0.5, 1.0
    phi = 2 * math.pi * np.arange(n) / n
    pts = np.vstack([[0, 0], np.column_stack([rr * np.cos(phi), rr * np.sin(phi)])])
    a = voronoi_areas(pts, R)
    apothem = rr / 2
    centre = n * apothem**2 * math.tan(math.pi / n)
    assert a[0] == pytest.approx(centre, rel=1e-12)
    assert np.allclose(a[1:], (math.pi * R**2 - centre) / n, rtol=1e-6)


def test_paper_probes_start_on_the_paper_particles(paper_case):
    """The probes are the case's material points (sph/tracers.py); at the paper's layout
    each starts exactly on a particle: paper particles 1, 2, 8, 21, 39, 63 are the bottom
    layer's rings 0..5 at φ = 0, and the layer-8 and layer-12 probes sit on their layers."""
    from sph.tracers import RING_TRACERS, initial_tracers

    lay = build_layout(paper_case)
    x0, first = initial_tracers(paper_case.probes)
    names = [p.name for p in paper_case.probes]
    for name, r in [("p1", 0.0), ("p2", 0.05), ("p8", 0.095), ("p21", 0.14), ("p39", 0.185), ("p63", 0.23)]:
        t = x0[first[names.index(name)]]
        assert np.hypot(t[0], t[1]) == pytest.approx(r, abs=1e-15) and t[2] == pytest.approx(0.0234375, abs=1e-15)
        assert np.min(np.linalg.norm(lay.position - t, axis=1)) < 1e-12       # a particle is there
    k = names.index("p8")
    assert first[k + 1] - first[k] == RING_TRACERS and first[1] - first[0] == 1      # p1 is on the axis
    for name, layer in (("p2_L8", 7.5), ("p21_L12", 11.5)):
        t = x0[first[names.index(name)]]
        assert t[2] == pytest.approx(layer * 0.046875, abs=1e-12)
        assert np.min(np.linalg.norm(lay.position - t, axis=1)) < 1e-12


def test_paper_layout_needs_the_paper_geometry():
    case = load_case(PAPER, {"geometry.radius": "0.3 cm"})
    with pytest.raises(CaseError, match="sph.layout.*paper.*geometry.radius"):
        build_layout(case)


@pytest.mark.parametrize("layout", ["paper", "rings", "lattice"])
@pytest.mark.parametrize("resolution", [1, 2])
def test_memory_estimate_bounds_the_particle_count(layout, resolution):
    """The memory check sizes a run before any allocation (design §10), from the case alone:
    exact for the paper model at resolution 1 (1472), and otherwise never below the real
    count nor above it by more than the 25 % its planning margin allows for."""
    from impact.host import estimated_size

    case = load_case(PAPER, {"sph.layout": layout, "sph.resolution": resolution})
    n = build_layout(case).n
    estimate = estimated_size(case, "sph")
    if layout == "paper" and resolution == 1:
        assert estimate == n == 1472
    assert n <= estimate <= 1.25 * n
