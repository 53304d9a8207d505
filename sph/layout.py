"""Initial particles: positions, Voronoi masses, ring membership (design §1, §4; paper §3).

Every layout stacks identical cross-sections in layers of height ΔH. A particle's mass is
m = ΔS·ΔH·ρ0 with ΔS the area of its Voronoi cell in the cross-section, closed by the
cross-section's boundary circle (paper §3), so the masses sum to ρ0πR²H.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
from numba import njit
from scipy.spatial import Voronoi

from impact.case import Case, CaseError

from .parameters import base_spacing

# The paper's particle model (design §1): for R = 0.24 cm, H = 0.75 cm only.
PAPER_MODEL = {
    "radius": 0.24, "height": 0.75, "layers": 16,
    "ring_radii": (0.0, 0.05, 0.095, 0.14, 0.185, 0.23),
    "ring_counts": (1, 6, 12, 18, 24, 31),
    "ring_spacing": 0.045,      # refined by the resolution factor for k > 1
}
BOUNDARY_POLYGON_SIDES = 4096   # the circle, as a polygon scaled to the exact area πR²


@dataclasses.dataclass
class Layout:
    position: np.ndarray      # (N, 3) cm
    mass: np.ndarray          # (N,) g
    ring: np.ndarray          # (N,) id of the particle's ring (same radius and layer)
    layer: np.ndarray         # (N,) layer index from the wall, 0-based
    spacing: float            # (volume per particle)^(1/3), the h reference; in r–z (area per particle)^(1/2)
    layer_height: float
    description: str
    area: np.ndarray | None = None   # (N,) cm², r–z only: each ring's cell in the r–z plane

    @property
    def n(self):
        return len(self.mass)


@njit(cache=True)
def _clip_halfplane(poly, point, normal):
    """Sutherland–Hodgman: the part of convex `poly` where (x − point)·normal ≤ 0."""
    n = poly.shape[0]
    out = np.empty((2 * n + 2, 2))
    k = 0
    for i in range(n):
        a = poly[i]
        b = poly[(i + 1) % n]
        da = (a[0] - point[0]) * normal[0] + (a[1] - point[1]) * normal[1]
        db = (b[0] - point[0]) * normal[0] + (b[1] - point[1]) * normal[1]
        if da <= 0.0:
            # (Element by element: a row assignment compiles numpy's broadcasting and its
            # error messages, seconds of the cold start.)
            out[k, 0] = a[0]
            out[k, 1] = a[1]
            k += 1
        if (da < 0.0 < db) or (db < 0.0 < da):
            s = da / (da - db)
            out[k, 0] = a[0] + s * (b[0] - a[0])
            out[k, 1] = a[1] + s * (b[1] - a[1])
            k += 1
    return out[:k].copy()


def _polygon_area(poly):
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def voronoi_areas(points: np.ndarray, radius: float) -> np.ndarray:
    """Areas of the Voronoi cells of 2D `points`, each cell cut by the disk of `radius`.

    Far sentinel points close the unbounded cells of the hull; their cells lie far outside
    the disk, so the real cells tile the disk exactly (Σ areas = πR² to round-off).
    """
    n = len(points)
    if n == 1:
        return np.array([math.pi * radius ** 2])
    far = 100.0 * radius
    angles = np.linspace(0.0, 2 * math.pi, 8, endpoint=False)
    sentinels = far * np.column_stack([np.cos(angles), np.sin(angles)])
    vor = Voronoi(np.vstack([points, sentinels]))
    m = BOUNDARY_POLYGON_SIDES
    # Scale the polygon so its area is exactly πR²: ½·m·Rp²·sin(2π/m) = πR².
    rp = radius * math.sqrt(2 * math.pi / (m * math.sin(2 * math.pi / m)))
    theta = np.linspace(0.0, 2 * math.pi, m, endpoint=False)
    disk = rp * np.column_stack([np.cos(theta), np.sin(theta)])
    neighbours = [[] for _ in range(n)]
    for a, b in vor.ridge_points:
        if a < n:
            neighbours[a].append(b)
        if b < n:
            neighbours[b].append(a)
    all_points = vor.points
    areas = np.empty(n)
    for i in range(n):
        poly = disk
        for j in neighbours[i]:
            mid = 0.5 * (all_points[i] + all_points[j])
            poly = _clip_halfplane(poly, mid, all_points[j] - all_points[i])
            if len(poly) == 0:
                break
        areas[i] = _polygon_area(poly) if len(poly) >= 3 else 0.0
    return areas


def _ring_cross_section(radii, counts):
    xy, ring = [], []
    for j, (r, n) in enumerate(zip(radii, counts)):
        phi = 2 * math.pi * np.arange(n) / n
        xy.append(np.column_stack([r * np.cos(phi), r * np.sin(phi)]))
        ring.append(np.full(n, j))
    return np.vstack(xy), np.concatenate(ring)


def _rings_for_spacing(radius, spacing):
    """Centre particle and rings of near-uniform spacing; the outer cells end at R."""
    n_rings = max(1, int(round(radius / spacing - 0.5)))
    dr = radius / (n_rings + 0.5)
    radii = [0.0] + [j * dr for j in range(1, n_rings + 1)]
    counts = [1] + [max(3, int(round(2 * math.pi * j))) for j in range(1, n_rings + 1)]
    return radii, counts


def _lattice_cross_section(radius, spacing):
    n = int(math.ceil(radius / spacing)) + 1
    i = np.arange(-n, n + 1) * spacing
    x, y = np.meshgrid(i, i, indexing="ij")
    x, y = x.ravel(), y.ravel()
    r = np.hypot(x, y)
    keep = r <= radius - 0.5 * spacing + 1e-12 * radius
    xy = np.column_stack([x[keep], y[keep]])
    # A "ring" of a lattice: the points of one layer at the same distance from the axis.
    _, ring = np.unique(np.round(r[keep] / spacing, 9), return_inverse=True)
    return xy, ring


def _stack(xy, ring_in_section, areas, n_layers, height, rho0, description):
    dz = height / n_layers
    n_sec = len(xy)
    n_ring = int(ring_in_section.max()) + 1
    z = (np.arange(n_layers) + 0.5) * dz
    position = np.empty((n_sec * n_layers, 3))
    position[:, 0] = np.tile(xy[:, 0], n_layers)
    position[:, 1] = np.tile(xy[:, 1], n_layers)
    position[:, 2] = np.repeat(z, n_sec)
    layer = np.repeat(np.arange(n_layers), n_sec)
    ring = layer * n_ring + np.tile(ring_in_section, n_layers)
    mass = np.tile(areas, n_layers) * dz * rho0
    volume = areas.sum() * height
    spacing = (volume / len(mass)) ** (1.0 / 3.0)
    return Layout(position, mass, ring, layer, spacing, dz, description)


def _check_paper_geometry(case: Case):
    """CaseError unless the case has the paper's R and H, which its particle model needs."""
    for key, want in (("geometry.radius", PAPER_MODEL["radius"]), ("geometry.height", PAPER_MODEL["height"])):
        if not math.isclose(case[key], want, rel_tol=1e-9):
            raise CaseError(f"{case.source}: key 'sph.layout' has value 'paper', which needs {key} = {want} cm "
                            f"(the paper's particle model), but {key} = {case[key]!r} cm; "
                            f"allowed for this geometry: 'rings' or 'lattice'")


def build_layout(case: Case) -> Layout:
    """The particles of `case` at its resolution (design §4)."""
    R, H, rho0 = case.radius, case.height, case.rho0
    k = case["sph.resolution"]
    kind = case["sph.layout"]
    if kind == "paper":
        _check_paper_geometry(case)
        if k == 1:
            xy, ring = _ring_cross_section(PAPER_MODEL["ring_radii"], PAPER_MODEL["ring_counts"])
            desc = "paper: 16 layers x 92 particles (rings 1+6+12+18+24+31), Voronoi masses"
        else:
            radii, counts = _rings_for_spacing(R, PAPER_MODEL["ring_spacing"] / k)
            xy, ring = _ring_cross_section(radii, counts)
            desc = f"paper refined x{k}: {PAPER_MODEL['layers'] * k} layers x {len(xy)} particles, Voronoi masses"
        n_layers = PAPER_MODEL["layers"] * k
    else:
        spacing = base_spacing(case) / k
        n_layers = max(1, int(round(H / spacing)))
        if kind == "rings":
            xy, ring = _ring_cross_section(*_rings_for_spacing(R, spacing))
        else:
            xy, ring = _lattice_cross_section(R, spacing)
        desc = f"{kind}: {n_layers} layers x {len(xy)} particles, spacing {spacing:.5g} cm, Voronoi masses"
    areas = voronoi_areas(xy, R)
    return _stack(xy, ring, areas, n_layers, H, rho0, desc)


def _rz_cells(radii, radius):
    """The r–z cells of rings at `radii` (ascending, the first 0 or not): bounded by the
    midpoints between neighbours, by the axis and by R. Returns (inner, outer) edges."""
    radii = np.asarray(radii, dtype=float)
    mid = 0.5 * (radii[1:] + radii[:-1])
    return np.concatenate(([0.0], mid)), np.concatenate((mid, [radius]))


def build_rz_layout(case: Case) -> Layout:
    """The r–z particles of `case` (sph.geometry = "axisymmetric", design §4.8): the radii of
    the 3D layout's rings (the paper's, rings or the lattice's columns, the axis included)
    times its layers, each particle a ring whose mass is ρ0 × the exact volume of its cell
    π(r_out² − r_in²)ΔH, so the masses sum to ρ0πR²H."""
    R, H, rho0 = case.radius, case.height, case.rho0
    k = case["sph.resolution"]
    kind = case["sph.layout"]
    if kind == "paper":
        _check_paper_geometry(case)
        radii = PAPER_MODEL["ring_radii"] if k == 1 else _rings_for_spacing(R, PAPER_MODEL["ring_spacing"] / k)[0]
        n_layers = PAPER_MODEL["layers"] * k
    else:
        spacing = base_spacing(case) / k
        n_layers = max(1, int(round(H / spacing)))
        if kind == "rings":
            radii = _rings_for_spacing(R, spacing)[0]
        else:
            radii = [i * spacing for i in range(int((R - 0.5 * spacing) / spacing + 1e-9) + 1)]
    inner, outer = _rz_cells(radii, R)
    dz = H / n_layers
    n_col = len(radii)
    position = np.zeros((n_col * n_layers, 3))
    position[:, 0] = np.tile(radii, n_layers)
    position[:, 2] = np.repeat((np.arange(n_layers) + 0.5) * dz, n_col)
    mass = np.tile(math.pi * (outer ** 2 - inner ** 2) * dz * rho0, n_layers)
    area = np.tile((outer - inner) * dz, n_layers)
    layer = np.repeat(np.arange(n_layers), n_col)
    ring = layer * n_col + np.tile(np.arange(n_col), n_layers)
    spacing = math.sqrt(R * H / len(mass))
    desc = f"r-z {kind}{'' if k == 1 else f' refined x{k}'}: {n_layers} layers x {n_col} rings, exact ring masses"
    return Layout(position, mass, ring, layer, spacing, dz, desc, area)
