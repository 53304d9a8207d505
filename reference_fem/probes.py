"""The FEM's probes (design §1 "probes"): material points, each in its element with the
shape-function weights at its initial (r, z); the ALE rezone carries them as tracers. Their
values go into the history's `<probe>.<q>` columns."""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from impact.contract import LAYER_QUANTITIES, PROBE_QUANTITIES, layer_name

from .ale import locate
from .mesh import AxisymmetricMesh


class ProbePoint:
    """A material point: its element and the shape-function weights at its (r, z)."""

    def __init__(self, name, r, z, mesh: AxisymmetricMesh, layer: bool = False):
        dr, dz = mesh.element_size
        nr, nz = mesh.shape
        i = min(int(r / dr), nr - 1)
        j = min(int(z / dz), nz - 1)
        corners = mesh.nodes[mesh.elements]
        lo = corners.min(axis=1)
        hit = np.flatnonzero((np.abs(lo[:, 0] - i * dr) < 1e-9 * dr) & (np.abs(lo[:, 1] - j * dz) < 1e-9 * dz))
        self.name, self.r0, self.z0, self.layer = name, r, z, layer
        self.element = int(hit[0])
        nodes = mesh.elements[self.element]
        # Bilinear weights on the initial rectangle: N_a = (1 ± ξ)(1 ± η)/4.
        xi = (r - lo[self.element, 0]) / dr
        eta = (z - lo[self.element, 1]) / dz
        w = []
        for n in nodes:
            rn, zn = mesh.nodes[n]
            wr = xi if rn > lo[self.element, 0] + 0.5 * dr else 1.0 - xi
            wz = eta if zn > lo[self.element, 1] + 0.5 * dz else 1.0 - eta
            w.append(wr * wz)
        self.nodes, self.weights = nodes, np.array(w)

    def position(self, x):
        return self.weights @ x[self.nodes]

    def move_to(self, element, weights, conn):
        self.element, self.nodes, self.weights = element, conn[element], np.asarray(weights, dtype=float)

    def follow(self, x_old, x_new, conn, nr, nz):
        """A tracer (design §5 ALE): the material point where the mesh carried it, found again
        in the rezoned mesh."""
        element, weights = locate(x_new, conn, self.position(x_old), self.element, nr, nz)
        if element >= 0:
            self.move_to(element, weights, conn)


@njit(cache=True)
def probe_values(x, v, p, rho, element, nodes, weights, r0):
    """Per probe (its element, its 4 nodes and their weights): p, ρ, u_r, v_r, v_z, the
    history's probe columns in PROBE_QUANTITIES order. Each nodal mean is summed from 0.0 in
    node order, as numpy sums 4 terms, so the records do not depend on which computes them.
    An eroded element carries no pressure and holds no body: its probe's p and ρ are NaN
    (its motion, from the nodes, goes on)."""
    out = np.empty((element.shape[0], 5))
    for k in range(element.shape[0]):
        gone = rho[element[k]] == 0.0
        out[k, 0] = math.nan if gone else p[element[k]]
        out[k, 1] = math.nan if gone else rho[element[k]]
        r_now = 0.0
        vr = 0.0
        vz = 0.0
        for a in range(4):
            r_now += weights[k, a] * x[nodes[k, a], 0]
            vr += weights[k, a] * v[nodes[k, a], 0]
            vz += weights[k, a] * v[nodes[k, a], 1]
        out[k, 2] = r_now - r0[k]
        out[k, 3] = vr
        out[k, 4] = vz
    return out


class ProbeTable:
    """The probes' elements, nodes, weights and r0 as arrays, and their history columns, for
    `probe_values`. ALE moves the probes (`ProbePoint.move_to`), and whoever moves them
    drops the table (`State.probe_table = None`), so it is rebuilt at the next row."""

    def __init__(self, probes):
        n = len(probes)
        self.element = np.array([pp.element for pp in probes], dtype=np.int64)
        self.nodes = np.array([pp.nodes for pp in probes], dtype=np.int64).reshape(n, 4)
        self.weights = np.array([pp.weights for pp in probes], dtype=float).reshape(n, 4)
        self.r0 = np.array([pp.r0 for pp in probes], dtype=float)
        # A case probe's columns are PROBE_QUANTITIES, a layer point's LAYER_QUANTITIES; `pick`
        # takes them from probe_values' rows, flattened.
        self.columns, pick = [], []
        for k, pp in enumerate(probes):
            for q in LAYER_QUANTITIES if pp.layer else PROBE_QUANTITIES:
                self.columns.append(f"{pp.name}.{q}")
                pick.append(len(PROBE_QUANTITIES) * k + PROBE_QUANTITIES.index(q))
        self.pick = np.array(pick, dtype=np.int64)


def bottom_layer(mesh: AxisymmetricMesh) -> list:
    """The bottom layer (impact/contract.py LAYER_QUANTITIES): a tracer at the centre of each
    element of the mesh's lowest row, ordered by radius, as the SPH's lowest particle row
    sits half a spacing above the wall."""
    dr, dz = mesh.element_size
    return [ProbePoint(layer_name(i), (i + 0.5) * dr, 0.5 * dz, mesh, layer=True) for i in range(mesh.shape[0])]
