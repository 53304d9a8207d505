"""The ALE remesh (reference_fem/remesh.py): a new grid over the same body and the overlap
remap onto it, on small meshes whose exact integrals are known."""
import numpy as np
import pytest

from reference_fem.ale import element_moments
from reference_fem.smoothing import min_scaled_jacobian
from reference_fem.remesh import (overlap_remap, overlap_remap_elements, remeshed_nodes, remeshed_shape)

from .test_ale import _grid, _lumped

NR, NZ = 8, 12


def _curved(nr, nz):
    """A valid, non-rectangular body: the tensor grid under a smooth map that keeps r = 0 and
    z = 0 in place and bends the outer side and the top."""
    x = _grid(nr, nz)
    r, z = x[:, 0], x[:, 1]
    return np.column_stack([r * (1.0 + 0.8 * z), z * (1.0 - 0.9 * r)])


@pytest.fixture(scope="module")
def grids():
    old = _curved(NR, NZ)
    nr2, nz2 = 11, 7
    new = remeshed_nodes(old, NR, NZ, nr2, nz2)
    # Both grids must be valid, or the test says nothing.
    assert min_scaled_jacobian(old, NR, NZ) > 0.5 and min_scaled_jacobian(new, nr2, nz2) > 0.3
    return old, new, nr2, nz2


def test_remeshed_shape_makes_the_average_element_square():
    # Elements 4× longer along i than along j: doubling the i divisions and halving the j
    # divisions makes them square, with the element count kept (design §5 ALE, remesh).
    x = _grid(10, 40, radius=1.0, height=1.0)     # Δr = 0.1, Δz = 0.025
    assert remeshed_shape(x, 10, 40) == (20, 20)


def test_remeshed_nodes_lie_on_the_old_boundary(grids):
    old, new, nr2, nz2 = grids
    p = new.reshape(nr2 + 1, nz2 + 1, 2)
    assert np.all(p[0, :, 0] == 0.0) and np.all(p[:, 0, 1] == 0.0)     # axis and wall
    # The outer side of `_curved` is the straight line r = 0.24(1 + 0.8z/(1 − 0.9·0.24)), so
    # every node resampled along its polyline is on that line (to round-off).
    outer = p[-1]
    assert np.allclose(outer[:, 0], 0.24 * (1.0 + 0.8 * outer[:, 1] / (1.0 - 0.9 * 0.24)), rtol=1e-12, atol=0)


def test_overlap_remap_conserves_and_is_exact_for_linear_fields(grids):
    """Mass, energy and both momenta are conserved to 1e-12 relative (each old element gives
    exactly what it held); a linear density is remapped exactly into every new element
    (1e-12), and a linear specific energy at constant density too, because the limiter
    leaves a linear field alone and the boundary is the same polyline."""
    old, new, nr2, nz2 = grids
    vol, cen = element_moments(old, NR, NZ)
    vol2, cen2 = element_moments(new, nr2, nz2)
    mass = vol * (2.5 + 3.0 * cen[:, 0] - 2.0 * cen[:, 1])
    energy = vol * 2.0 * (1e-3 + 2e-3 * cen[:, 0] + 5e-4 * cen[:, 1])
    rng = np.random.default_rng(5)
    momentum = mass[:, None] * rng.normal(0.0, 0.01, (NR * NZ, 2))
    m2, _, p2 = overlap_remap_elements(old, NR, NZ, new, nr2, nz2, mass, 2.0 * vol, momentum)
    assert m2.sum() == pytest.approx(mass.sum(), rel=1e-12)
    assert np.allclose(p2.sum(axis=0), momentum.sum(axis=0), rtol=1e-12, atol=0)
    assert np.allclose(m2, vol2 * (2.5 + 3.0 * cen2[:, 0] - 2.0 * cen2[:, 1]), rtol=1e-12, atol=0)
    m3, u3, _ = overlap_remap_elements(old, NR, NZ, new, nr2, nz2, 2.0 * vol, energy, momentum)
    assert u3.sum() == pytest.approx(energy.sum(), rel=1e-12)
    assert np.allclose(m3, 2.0 * vol2, rtol=1e-12, atol=0)
    assert np.allclose(u3, vol2 * 2.0 * (1e-3 + 2e-3 * cen2[:, 0] + 5e-4 * cen2[:, 1]), rtol=1e-12, atol=0)


def test_remeshing_onto_the_same_grid_changes_nothing(grids):
    old = grids[0]
    vol, cen = element_moments(old, NR, NZ)
    m_el = vol * (2.5 + cen[:, 0])
    nodal = _lumped(old, NR, NZ, m_el)
    v = np.column_stack([0.002 * old[:, 0], -0.01 + 0.001 * old[:, 1]])
    same = remeshed_nodes(old, NR, NZ, NR, NZ)
    assert np.allclose(same, old, rtol=0, atol=1e-15)
    m2, u2, nodal2, v2, e_remap = overlap_remap(old, NR, NZ, same, NR, NZ, m_el, 1e-4 * m_el, nodal, v,
                                                same[:, 0] == 0.0, np.zeros(len(old), bool))
    # Each element overlaps only itself (neighbours share an edge, zero area): all unchanged
    # to round-off of the clipping and the nodal gather.
    assert np.allclose(m2, m_el, rtol=1e-12, atol=0) and np.allclose(nodal2, nodal, rtol=1e-12, atol=0)
    assert np.allclose(v2, v, rtol=0, atol=1e-15) and abs(e_remap) < 1e-20


def test_a_uniform_translation_stays_uniform_and_energy_is_kept(grids):
    """A rigid translation is remapped exactly (element momenta m·v, fluxes mass × v); with a
    random velocity, K + U − (the recorded remap energy) is conserved to 1e-12."""
    old, new, nr2, nz2 = grids
    vol, _ = element_moments(old, NR, NZ)
    m_el = 2.5 * vol
    nodal = _lumped(old, NR, NZ, m_el)
    v = np.tile([0.0, -0.01], (len(old), 1))
    none = np.zeros(len(new), bool)
    _, _, _, v2, e_remap = overlap_remap(old, NR, NZ, new, nr2, nz2, m_el, np.zeros_like(m_el), nodal, v,
                                         none, none)
    assert np.allclose(v2, v[0], rtol=0, atol=1e-16) and abs(e_remap) < 1e-20
    rng = np.random.default_rng(7)
    v = rng.normal(0.0, 0.01, (len(old), 2))
    internal = m_el * rng.uniform(0.0, 1e-3, NR * NZ)
    m2, u2, nodal2, v2, e_remap = overlap_remap(old, NR, NZ, new, nr2, nz2, m_el, internal, nodal, v, none, none)
    assert nodal2.sum() == pytest.approx(m_el.sum(), rel=1e-12)
    assert np.allclose((nodal2[:, None] * v2).sum(axis=0), (nodal[:, None] * v).sum(axis=0), rtol=1e-12, atol=0)
    before = 0.5 * (nodal * (v * v).sum(axis=1)).sum() + internal.sum()
    after = 0.5 * (nodal2 * (v2 * v2).sum(axis=1)).sum() + u2.sum() - e_remap
    assert after == pytest.approx(before, rel=1e-12)
