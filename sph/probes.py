"""The SPH's probes (design §7): the case's material points as tracers (sph/tracers.py), the
particle nearest each point at t = 0 followed as itself (the paper's Fig. 7 plots particles),
their history columns, and the history row of t^n."""
from __future__ import annotations

import numpy as np

from impact.contract import LAYER_QUANTITIES, PARTICLE_QUANTITIES, PROBE_QUANTITIES, layer_name
from impact.integrals import cylindrical, history_integrals

from .body import body_extent
from .tracers import RING_TRACERS, initial_tracers, probe_values


class ProbeTable:
    """The case's probes as tracers (sph/tracers.py): their first tracer of each, their
    initial radii, and their history columns."""

    MEASURED_BY = (f"a passive tracer at the case's material point (r0, z0), moved with the Shepard-normalised kernel "
                   f"interpolate of the particles' velocity; p, rho and v interpolated the same way; the ring mean over "
                   f"{RING_TRACERS} tracers at (r0, z0) around the axis (sph/tracers.py)")

    MEASURED_BY_RZ = ("a passive tracer at the case's material point (r0, z0) of the r–z plane, moved with the "
                      "Shepard-normalised kernel interpolate of the particles' velocity; p, rho and v interpolated the "
                      "same way; the ring mean is the point's value (axisymmetry) (sph/tracers.py)")

    def __init__(self, probes, radius: float, density: float, layout_x, axisymmetric: bool = False):
        self.names = [pr.name for pr in probes]
        self.radius = radius              # the body's initial radius: impact/integrals.py's cylinder
        self.density = density            # ρ0: impact/integrals.py's sheet thickness
        self.axisymmetric = axisymmetric
        x0, self.first = initial_tracers(probes, 1 if axisymmetric else RING_TRACERS)
        self.measured_by = self.MEASURED_BY_RZ if axisymmetric else self.MEASURED_BY
        self.r0 = np.array([pr.r for pr in probes], dtype=float)
        # The initial (r, z) of each probe's first tracer, as measured from its position.
        self.measured = [(float(np.hypot(*x0[k, :2])), float(x0[k, 2])) for k in self.first[:-1]]
        self.columns = [f"{name}.{q}" for name in self.names for q in PROBE_QUANTITIES]
        self.ring_columns = [f"{name}.ring.{q}" for name in self.names for q in PROBE_QUANTITIES]
        # The particle nearest each probe's first tracer at t = 0, by its layout index: in the
        # paper's layout the paper's own particle (1, 2, 8, 21, 39, 63 in the bottom layer).
        layout_x = np.asarray(layout_x, dtype=float)
        self.particle = np.array([int(np.argmin(((layout_x - x0[k]) ** 2).sum(axis=1))) for k in self.first[:-1]],
                                 dtype=np.int64)
        self.particle_r0 = np.hypot(layout_x[self.particle, 0], layout_x[self.particle, 1])
        self.particle_columns = [f"{name}.particle.{q}" for name in self.names for q in PARTICLE_QUANTITIES]
        # The bottom layer (impact/contract.py LAYER_QUANTITIES): followed as particles, like the probes'.
        self.layer = bottom_layer(layout_x, axisymmetric)
        self.layer_r0 = np.hypot(layout_x[self.layer, 0], layout_x[self.layer, 1])
        self.layer_z0 = float(layout_x[self.layer[0], 2]) if len(self.layer) else 0.0
        self.layer_names = [layer_name(k) for k in range(len(self.layer))]
        self.layer_columns = [f"{name}.{q}" for name in self.layer_names for q in LAYER_QUANTITIES]

    def layer_summary(self) -> dict:
        return {"names": self.layer_names, "r0": self.layer_r0.tolist(), "z0": self.layer_z0,
                "particle": self.layer.tolist(),
                "measured_by": "the particles of the layout's lowest row, one per ring (the one nearest azimuth 0), "
                               "each followed as itself, ordered by initial radius (sph/probes.py bottom_layer)"}

    def summary(self) -> dict:
        return {name: {"r0": r, "z0": z, "measured_by": self.measured_by,
                       "ring_tracers": int(self.first[k + 1] - self.first[k]),
                       "particle": int(self.particle[k]), "particle_r0": float(self.particle_r0[k])}
                for k, (name, (r, z)) in enumerate(zip(self.names, self.measured))}

    def particle_values(self, x, v, position_of, which, r0) -> list:
        """(u_r, v_r) of the particles of layout indices `which` (a probe's particle, the layer's),
        initial radii `r0`, in PARTICLE_QUANTITIES order per particle, from the state in storage
        order (`position_of` maps a layout index to its storage place)."""
        k = position_of[which]
        if self.axisymmetric:           # r–z particles are stored at (r, 0, z)
            r, v_r = x[k, 0], v[k, 0]
        else:
            r, v_r = cylindrical(x[k], v[k])
        return np.column_stack([r - r0, v_r]).ravel().tolist()


def bottom_layer(layout_x, axisymmetric: bool) -> np.ndarray:
    """Layout indices of the lowest particle row, one per ring, ordered by initial radius: in
    3D the ring's particle nearest azimuth 0 (the paper numbers each ring from there: 1, 2, 8,
    21, 39, 63 in its layout), in r–z every particle of the row (each is a ring)."""
    x = np.asarray(layout_x, dtype=float)
    z = x[:, 2]
    scale = max(float(np.ptp(z)), float(np.abs(x).max()), 1e-300)
    row = np.flatnonzero(np.abs(z - z.min()) <= 1e-9 * scale)
    r = np.hypot(x[row, 0], x[row, 1])
    if axisymmetric:
        return row[np.argsort(r, kind="stable")].astype(np.int64)
    azimuth = np.abs(np.arctan2(x[row, 1], x[row, 0]))
    ring = np.round(r / (1e-9 * scale)).astype(np.int64)    # equal radii to round-off
    chosen = {}
    for k in np.lexsort((azimuth, ring)):                   # by ring, then nearest azimuth 0 first
        chosen.setdefault(int(ring[k]), int(row[k]))
    return np.array([chosen[q] for q in sorted(chosen)], dtype=np.int64)


def history_row(t, x, v, m, tracer_x, at_tracers, table: ProbeTable, kinetic, internal, contact, wall_force, body,
                position_of):
    # The probes from their tracers in one compiled pass; the shape in another.
    point, ring_mean = probe_values(tracer_x, at_tracers, table.first, table.r0)
    point, ring_mean = point.ravel(), ring_mean.ravel()
    radius, height = body_extent(x)
    row = {"t": t}
    row.update(zip(table.columns, point.tolist()))
    row.update(zip(table.ring_columns, ring_mean.tolist()))
    row.update(zip(table.particle_columns, table.particle_values(x, v, position_of, table.particle, table.particle_r0)))
    row.update(zip(table.layer_columns, table.particle_values(x, v, position_of, table.layer, table.layer_r0)))
    row["energy.kinetic"] = kinetic
    row["energy.internal"] = internal
    row["energy.contact"] = contact
    row["energy.total"] = kinetic + internal + contact
    row["wall.force"] = wall_force
    row["shape.radius"] = radius
    row["shape.height"] = height
    row["shape.radius_body"], row["shape.height_body"], row["shape.detached_mass"] = body
    # r–z particles are rings stored at (r, 0, z): x and v_x are already r and v_r.
    r, v_r = (x[:, 0], v[:, 0]) if table.axisymmetric else cylindrical(x, v)
    row.update(history_integrals(r, x[:, 2], v_r, v[:, 2], m, table.radius, table.density))
    return row
