"""The FEM's ALE rezone and remap (reference_fem/ale.py) on small tensor meshes."""
import numpy as np
import pytest

from reference_fem.grid import grid_order
from reference_fem.ale import corner_volumes, element_moments, remap, remap_element_fields
from reference_fem.smoothing import min_scaled_jacobian, smooth_mesh

NR, NZ = 8, 10


def _grid(nr=NR, nz=NZ, radius=0.24, height=0.3):
    r, z = np.meshgrid(np.linspace(0, radius, nr + 1), np.linspace(0, height, nz + 1), indexing="ij")
    return np.column_stack([r.ravel(), z.ravel()])


def _lumped(x, nr, nz, m_el):
    """Nodal masses Σ_e m_e·(corner volume)/(element volume): the lumped mass of piecewise
    constant densities, as the remap's corner masses gather them."""
    order = grid_order(nr, nz)
    cv = corner_volumes(x, nr, nz)
    nodal = np.zeros(len(x))
    np.add.at(nodal, order.ravel(), ((m_el / cv.sum(axis=1))[:, None] * cv).ravel())
    return nodal


def _interior(nr=NR, nz=NZ):
    i, j = np.meshgrid(np.arange(nr + 1), np.arange(nz + 1), indexing="ij")
    return ((i > 0) & (i < nr) & (j > 0) & (j < nz)).ravel()


def _perturbed(x, amplitude, phase):
    """Interior nodes moved by a smooth field (boundary fixed): a distorted, valid mesh."""
    y = x.copy()
    inner = _interior()
    y[inner, 0] += amplitude * 0.03 * np.sin(40 * x[inner, 1] + phase) * np.sin(13 * x[inner, 0] + 1)
    y[inner, 1] += amplitude * 0.03 * np.cos(25 * x[inner, 0] + phase) * np.sin(10 * x[inner, 1] + 2)
    return y


def _exact_integrals(x, a, br, bz):
    """∫(a + br·r + bz·z) dV over each element, from the exact volumes and first moments."""
    vol, cen = element_moments(x, NR, NZ)
    return vol * (a + br * cen[:, 0] + bz * cen[:, 1]), vol


@pytest.fixture(scope="module")
def meshes():
    base = _grid()
    old, new = _perturbed(base, 0.15, 0.0), _perturbed(base, 0.15, 1.3)
    # Both must be valid meshes, or the test says nothing.
    assert min_scaled_jacobian(old, NR, NZ) > 0.3 and min_scaled_jacobian(new, NR, NZ) > 0.3
    return old, new


def test_volumes_of_both_forms_agree(meshes):
    # The Pappus polygon volume and the 2×2 Gauss ∫2πr dA of the bilinear map are the same
    # integral for straight-edged quads (round-off only).
    old, _ = meshes
    vol, _ = element_moments(old, NR, NZ)
    assert np.allclose(corner_volumes(old, NR, NZ).sum(axis=1), vol, rtol=1e-13, atol=0)


def test_remap_is_exact_for_constant_and_linear_fields(meshes):
    """Constant and linear density, and linear specific energy at constant density, are
    remapped exactly (to round-off, 1e-12 relative): the flux integrates the limited linear
    reconstruction over each swept region, and the limiter leaves a linear field alone."""
    old, new = meshes
    mass_old, vol_old = _exact_integrals(old, 2.5, 3.0, -4.0)
    mass_new_exact, vol_new = _exact_integrals(new, 2.5, 3.0, -4.0)
    energy_old = _exact_integrals(old, 1e-3, 2e-3, 5e-4)[0] * 2.0      # ρ = 2 constant, e linear
    zero = np.zeros((NR * NZ, 2))
    m, _, _ = remap_element_fields(old, new, NR, NZ, mass_old, 2.0 * vol_old, zero)
    assert np.allclose(m, mass_new_exact, rtol=1e-12, atol=0)
    m, u, _ = remap_element_fields(old, new, NR, NZ, 2.0 * vol_old, energy_old, zero)
    assert np.allclose(m, 2.0 * vol_new, rtol=1e-12, atol=0)
    assert np.allclose(u, _exact_integrals(new, 1e-3, 2e-3, 5e-4)[0] * 2.0, rtol=1e-12, atol=0)


def test_remap_conserves_mass_axial_momentum_and_energy(meshes):
    """Any fields: every interior flux leaves one element and enters another, so total mass
    and axial momentum are conserved to 1e-12 relative; the kinetic energy the remap loses
    goes to internal energy, so K + U (+ the recorded remap energy) is conserved too."""
    old, new = meshes
    rng = np.random.default_rng(3)
    order = grid_order(NR, NZ)
    vol, _ = element_moments(old, NR, NZ)
    m_el = vol * rng.uniform(2.0, 3.0, NR * NZ)
    internal = m_el * rng.uniform(0.0, 1e-3, NR * NZ)
    nodal = _lumped(old, NR, NZ, m_el)
    v = rng.normal(0.0, 0.01, (len(old), 2))
    on_axis = old[:, 0] == 0.0
    v[on_axis, 0] = 0.0
    m2, u2, nodal2, v2, remap_energy = remap(old, new, NR, NZ, order, m_el, internal, nodal, v, on_axis)
    _assert_conserved(m_el, internal, nodal, v, (m2, u2, nodal2, v2, remap_energy))


def _assert_conserved(m_el, internal, nodal, v, remapped):
    """A remap's totals against the state before it, to 1e-12 relative (fluxes between
    elements only): element and nodal mass, axial momentum, and K + U − energy.remap."""
    m2, u2, nodal2, v2, remap_energy = remapped
    assert m2.sum() == pytest.approx(m_el.sum(), rel=1e-12)
    assert nodal2.sum() == pytest.approx(m_el.sum(), rel=1e-12)
    assert (nodal2 * v2[:, 1]).sum() == pytest.approx((nodal * v[:, 1]).sum(), rel=1e-12)
    before = 0.5 * (nodal * (v * v).sum(axis=1)).sum() + internal.sum()
    after = 0.5 * (nodal2 * (v2 * v2).sum(axis=1)).sum() + u2.sum() - remap_energy
    assert after == pytest.approx(before, rel=1e-12)


def test_rezoning_a_mesh_onto_itself_changes_nothing(meshes):
    old, _ = meshes
    order = grid_order(NR, NZ)
    vol, _ = element_moments(old, NR, NZ)
    m_el = 2.5 * vol * (1 + old[order].mean(axis=1)[:, 0])
    nodal = _lumped(old, NR, NZ, m_el)
    v = np.column_stack([np.zeros(len(old)), -0.01 + 0.001 * old[:, 1]])
    m2, u2, nodal2, v2, e_remap = remap(old, old.copy(), NR, NZ, order, m_el, 1e-4 * m_el, nodal, v,
                                        old[:, 0] == 0.0)
    # No swept region, no flux: element fields unchanged bit for bit; the nodal gather of
    # the element momenta returns each node's velocity (to round-off of the shares).
    assert np.array_equal(m2, m_el)
    assert np.allclose(u2, 1e-4 * m_el, rtol=1e-12, atol=0)     # + the gather's round-off in K
    assert np.allclose(v2, v, rtol=0, atol=1e-15)
    # Winslow smoothing of a uniform rectangular mesh is a fixed point.
    uniform = _grid()
    assert np.allclose(smooth_mesh(uniform, NR, NZ, 20), uniform, rtol=0, atol=1e-14)


def test_a_uniform_translation_stays_uniform(meshes):
    """A uniform velocity (a rigid translation) is remapped exactly: element momenta are
    m_e·v, their fluxes mass flux × v."""
    old, new = meshes
    order = grid_order(NR, NZ)
    vol, _ = element_moments(old, NR, NZ)
    m_el = 2.5 * vol
    nodal = _lumped(old, NR, NZ, m_el)
    v = np.tile([0.0, -0.01], (len(old), 1))
    _, _, _, v2, e_remap = remap(old, new, NR, NZ, order, m_el, np.zeros_like(m_el), nodal, v, old[:, 0] == 0.0)
    assert np.allclose(v2, v, rtol=0, atol=1e-16) and abs(e_remap) < 1e-20


def test_smoothing_untangles_interior_and_keeps_the_boundary(meshes):
    """Winslow smoothing of a distorted mesh raises its quality; axis nodes stay on r = 0,
    wall nodes on z = 0, free-surface nodes where they were."""
    old, _ = meshes
    distorted = _perturbed(_grid(), 0.5, 0.4)
    smoothed = smooth_mesh(distorted, NR, NZ, 50)
    assert min_scaled_jacobian(smoothed, NR, NZ) > min_scaled_jacobian(distorted, NR, NZ)
    i, j = np.meshgrid(np.arange(NR + 1), np.arange(NZ + 1), indexing="ij")
    i, j = i.ravel(), j.ravel()
    assert np.all(smoothed[i == 0, 0] == 0.0) and np.all(smoothed[j == 0, 1] == 0.0)
    surface = (i == NR) | (j == NZ)
    assert np.array_equal(smoothed[surface], distorted[surface])


def _eroded_setup():
    """A distorted grid with a 2×2 block of eroded elements inside it, the fixed nodes the
    run derives from them (every node of an eroded element), and a state on it."""
    old = _perturbed(_grid(), 0.5, 0.4)
    order = grid_order(NR, NZ)
    alive = np.ones(NR * NZ, dtype=bool)
    for i, j in ((3, 4), (3, 5), (4, 4), (4, 5)):
        alive[i * NZ + j] = False
    fixed = np.zeros(len(old), dtype=bool)
    fixed[order[~alive].ravel()] = True
    vol, cen = element_moments(old, NR, NZ)
    m_el = vol * (2.5 + 3 * cen[:, 0] + 2 * cen[:, 1])
    v = np.column_stack([0.01 * old[:, 1], -0.01 + 0.02 * old[:, 0]])
    v[old[:, 0] == 0.0, 0] = 0.0
    return old, order, alive, fixed, m_el, v


def test_eroded_elements_are_left_alone_by_the_rezone_and_the_remap():
    """Erosion (reference_fem/rezone.py `erode`): the smoothing holds the eroded elements'
    nodes, so none of their faces sweeps anything, and the remap gives them back their
    mass, energy and momentum unchanged, bit for bit (no flux touches them), while the
    live elements are remapped conservatively: total mass and axial momentum to 1e-12
    relative (fluxes between elements only), and K + U − energy.remap to 1e-12."""
    old, order, alive, fixed, m_el, v = _eroded_setup()
    new = smooth_mesh(old, NR, NZ, 30, fixed=fixed, alive=alive)
    assert np.array_equal(new[fixed], old[fixed])
    assert np.abs(new[~fixed] - old[~fixed]).max() > 1e-3      # the rest did move
    internal = 1e-3 * m_el
    internal[~alive] = 0.0                                      # an eroded element holds none
    nodal = _lumped(old, NR, NZ, m_el)
    remapped = remap(old, new, NR, NZ, order, m_el, internal, nodal, v, old[:, 0] == 0.0, None, alive)
    m2, u2 = remapped[:2]
    assert np.array_equal(m2[~alive], m_el[~alive]) and np.array_equal(u2[~alive], internal[~alive])
    _assert_conserved(m_el, internal, nodal, v, remapped)


def test_a_folded_eroded_element_does_not_spoil_the_rezone_or_the_remap():
    """An eroded element may fold (its nodes move with no stress to stop them): the quality
    the rezone watches counts live elements only, and the remap stays finite and
    conservative around it (mass to 1e-12)."""
    old, order, alive, fixed, m_el, v = _eroded_setup()
    folded = old.copy()
    k = order[3 * NZ + 4, 2]               # the node shared by the four eroded elements
    folded[k] = old[order[3 * NZ + 4, 0]] - 0.01   # pulled across its element's far corner
    assert min_scaled_jacobian(folded, NR, NZ) < 0.0
    assert min_scaled_jacobian(folded, NR, NZ, alive) > 0.0
    new = smooth_mesh(folded, NR, NZ, 30, fixed=fixed, alive=alive)
    m2, u2, nodal2, v2, _ = remap(folded, new, NR, NZ, order, m_el, 1e-3 * m_el * alive, _lumped(old, NR, NZ, m_el),
                                  v, folded[:, 0] == 0.0, None, alive)
    assert np.isfinite(v2).all() and np.isfinite(u2).all()
    assert m2.sum() == pytest.approx(m_el.sum(), rel=1e-12)
    assert (m2[alive] > 0).all()
