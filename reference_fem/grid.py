"""The structured r–z grid (design §5): node and element indexing, the connectivity of a
grid of nr × nz elements and its node → element lists, and the body still connected to the
axis. Node (i, j) is i·(nz + 1) + j; element (i, j) is i·nz + j, its corners counter-clockwise
from (i, j). The Lagrangian mesh, the ALE rezone and the remesh all use this one order."""
from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from .forces import node_element_lists

# A node within this height of z = 0 rests on the wall (the contact lands nodes on it to round-off).
WALL_TOLERANCE = 1e-12


def grid_order(nr, nz):
    """(E, 4) node indices of each element in the (i,j), (i+1,j), (i+1,j+1), (i,j+1) order."""
    i, j = np.meshgrid(np.arange(nr), np.arange(nz), indexing="ij")
    i, j = i.ravel(), j.ravel()
    return np.stack([i * (nz + 1) + j, (i + 1) * (nz + 1) + j, (i + 1) * (nz + 1) + j + 1, i * (nz + 1) + j + 1],
                    axis=1).astype(np.int64)


def grid_topology(x, nr, nz, radius):
    """What a remeshed grid's connectivity gives the loop: conn (= grid order), order, the
    axis nodes, and the node → element lists of the force gather."""
    conn = grid_order(nr, nz)
    return (conn, conn, x[:, 0] <= 1e-12 * radius) + node_element_lists(conn, len(x))


class BodyTable:
    """The live elements face-connected to an axis element, and their nodes, for `body_extent`.
    They change only when an element is eroded (`alive` changes, in place) or the grid is
    remeshed (a new `conn`), so they are labelled again only then: labelling every row was a
    fifth of an ALE run once elements erode."""

    def __init__(self):
        self.conn = None     # the grid and the `alive` pattern the masks were labelled on
        self.alive = None
        self.masks = None

    def of(self, alive, nr, nz, conn, n_nodes):
        """(body element mask, body node mask), or None when no live element touches the axis."""
        if self.conn is not conn or not np.array_equal(self.alive, alive):
            self.conn, self.alive = conn, alive.copy()
            labels, _ = ndimage.label(alive.reshape(nr, nz))
            on_axis = np.unique(labels[0][labels[0] > 0])
            body = np.isin(labels.ravel(), on_axis)
            nodes = np.zeros(n_nodes, dtype=np.bool_)
            nodes[conn[body].ravel()] = True
            self.masks = (body, nodes) if body.any() else None
        return self.masks


def body_extent(x, alive, nr, nz, conn, m_el, table: BodyTable):
    """(largest r, largest z, detached mass fraction) of the body still connected to the
    axis (design §5 shape measures): the live elements face-connected to an axis element.
    Eroded elements count as detached; their mass stays on their nodes."""
    if alive.all():
        return float(x[:, 0].max()), float(x[:, 1].max()), 0.0
    masks = table.of(alive, nr, nz, conn, x.shape[0])
    if masks is None:
        return math.nan, math.nan, 1.0
    body, nodes = masks
    # (A max does not depend on the order of its terms: the nodes as a mask give the same.)
    return (float(x[nodes, 0].max()), float(x[nodes, 1].max()),
            1.0 - float(m_el[body].sum()) / float(m_el.sum()))
