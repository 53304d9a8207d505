"""What the FEM step writes and says (design §5, §7): the history row and the snapshot of
t^n, and the sentences that name the culprit when a check stops the run."""
from __future__ import annotations

import numpy as np

from impact.integrals import history_integrals

from .integrate import element_transit_times
from .probes import ProbeTable, probe_values
from .state import Ledger


def step_setter(length, c, vol_rate, cfg, x, conn):
    """The element whose transit time sets the step, as words (the collapse check's culprit)."""
    transit = element_transit_times(length, c, vol_rate, cfg.q1, cfg.q2)
    e = int(np.nanargmin(np.where(np.isnan(transit), -np.inf, transit)))
    return (f"the step is set by element {e}: length {length[e]:.4g} cm, c = {c[e]:.4g} cm/us, volume rate "
            f"{vol_rate[e]:.4g} /us, nodes {conn[e].tolist()} at {x[conn[e]].round(5).tolist()}")


def largest_energy_element(E, rho, p, x, conn):
    """The energy check's culprit: the element of largest internal energy, as words."""
    k = int(np.nanargmax(np.where(np.isfinite(E), np.abs(E), np.inf)))
    return (f"largest internal energy in element {k}: E = {E[k]:.6g}, rho = {rho[k]:.6g}, p = {p[k]:.6g}, "
            f"nodes {conn[k].tolist()} at {x[conn[k]].tolist()}")


def diagnose(t, x, v, E, rho, p, conn):
    """The first node or element in a non-physical state, as a sentence; None if all are sound."""
    node_bad = ~(np.isfinite(x).all(axis=1) & np.isfinite(v).all(axis=1))
    if node_bad.any():
        i = int(np.argmax(node_bad))
        return f"non-finite state at t = {t:.6g} us: node {i} at x = {x[i].tolist()}, v = {v[i].tolist()}"
    element_bad = ~(np.isfinite(E) & np.isfinite(p) & np.isfinite(rho))
    if element_bad.any():
        k = int(np.argmax(element_bad))
        return (f"non-finite state at t = {t:.6g} us: element {k} (nodes {conn[k].tolist()}): E = {E[k]!r}, "
                f"rho = {rho[k]!r}, p = {p[k]!r}")
    if (rho <= 0.0).any():
        k = int(np.argmax(rho <= 0.0))
        return f"density <= 0 at t = {t:.6g} us: element {k} (nodes {conn[k].tolist()}): rho = {rho[k]!r}"
    below = x[:, 1] < -1e-9
    if below.any():
        i = int(np.argmax(below))
        return f"node below the wall z = 0 at t = {t:.6g} us: node {i} at x = {x[i].tolist()}, v = {v[i].tolist()}"
    return None


def history_row(t, x, v, M, radius, density, p, rho, table: ProbeTable, ledger: Ledger, body):
    values = probe_values(x, v, p, rho, table.element, table.nodes, table.weights, table.r0)
    row = {"t": t}
    row.update(zip(table.columns, values.ravel()[table.pick].tolist()))
    row["energy.kinetic"] = ledger.kinetic
    row["energy.internal"] = ledger.internal
    row["energy.hourglass"] = ledger.hourglass_energy
    row["energy.contact"] = ledger.contact_energy
    row["energy.remap"] = ledger.remap_energy
    row["energy.eroded"] = ledger.eroded_energy
    row["energy.total"] = ledger.total()
    row["wall.force"] = ledger.wall_force
    row["shape.radius"] = float(x[:, 0].max())
    row["shape.height"] = float(x[:, 1].max())
    # Without erosion the mesh is one connected body, and its extent is the body's.
    row["shape.radius_body"], row["shape.height_body"], row["shape.detached_mass"] = body
    # The nodes with their lumped masses, as the SPH's particles (x is (r, z)).
    row.update(history_integrals(x[:, 0], x[:, 1], v[:, 0], v[:, 1], M, radius, density))
    return row


def snapshot_fields(x, v, p, rho, conn, n_nodes, alive) -> dict:
    """The snapshot of the mesh (RunRecordWriter.add_snapshot's fields): nodes, quads, nodal
    and element pressure and density, nodal velocity and the eroded flag."""
    # Element values to nodes by plain averaging, for the point data the contract asks for.
    count = np.bincount(conn.ravel(), minlength=n_nodes).astype(float)
    p_node = np.bincount(conn.ravel(), weights=np.repeat(p, 4), minlength=n_nodes) / count
    rho_node = np.bincount(conn.ravel(), weights=np.repeat(rho, 4), minlength=n_nodes) / count
    # One axis system for every snapshot (design §3): r along x, the axis along z, as the 3D
    # SPH writes its particles, so the meridian plane y = 0 overlays them in ParaView.
    zero = np.zeros(len(x))
    points = np.column_stack([x[:, 0], zero, x[:, 1]])
    velocity = np.column_stack([v[:, 0], zero, v[:, 1]])
    return {"points": points, "point_data": {"pressure": p_node, "density": rho_node, "velocity": velocity},
            "cells": [("quad", conn)],
            "cell_data": {"pressure": [p], "density": [rho], "eroded": [(~alive).astype(float)]}}
