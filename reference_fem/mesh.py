"""The r–z mesh of the cylinder and its lumped mass, from scikit-fem (design §5).

Q1 quadrilaterals (`MeshQuad.init_tensor`, `ElementQuad1`); the lumped mass is the row sum
of the consistent mass ∫ρ0 N_a N_b 2πr dA, assembled by scikit-fem on the initial mesh
(2×2 Gauss integrates r·N_a·N_b exactly, so Σ M = ρ0πR²H to round-off).
"""
from __future__ import annotations

import dataclasses

import numpy as np
from skfem import Basis, BilinearForm, ElementQuad1, MeshQuad, asm

from impact.case import Case


@dataclasses.dataclass
class AxisymmetricMesh:
    nodes: np.ndarray        # (N, 2) initial (r, z), cm
    elements: np.ndarray     # (E, 4) node indices, counter-clockwise in (r, z)
    lumped_mass: np.ndarray  # (N,) g, 2πr-weighted
    element_size: tuple      # (Δr, Δz) of the initial tensor mesh
    shape: tuple             # (elements along r, elements along z)

    @property
    def n_nodes(self):
        return len(self.nodes)

    @property
    def n_elements(self):
        return len(self.elements)


def build_mesh(case: Case) -> AxisymmetricMesh:
    size = case["fem.element_size"] / case["fem.refine"]
    nr = max(1, int(round(case.radius / size)))
    nz = max(1, int(round(case.height / size)))
    mesh = MeshQuad.init_tensor(np.linspace(0.0, case.radius, nr + 1), np.linspace(0.0, case.height, nz + 1))
    rho0 = case.rho0

    @BilinearForm
    def mass(u, v, w):
        return 2.0 * np.pi * w.x[0] * rho0 * u * v

    lumped = np.asarray(asm(mass, Basis(mesh, ElementQuad1())).sum(axis=1)).ravel()
    nodes = mesh.p.T.copy()
    elements = mesh.t.T.copy()
    # scikit-fem's tensor quads run clockwise in (r, z); the force kernels want counter-clockwise.
    r, z = nodes[elements, 0], nodes[elements, 1]
    signed = 0.5 * np.sum(r * np.roll(z, -1, axis=1) - np.roll(r, -1, axis=1) * z, axis=1)
    elements[signed < 0] = elements[signed < 0][:, ::-1]
    return AxisymmetricMesh(nodes, elements.astype(np.int64), lumped,
                            (case.radius / nr, case.height / nz), (nr, nz))
