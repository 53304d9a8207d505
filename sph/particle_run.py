"""What the 3D and the r–z SPH runs share as the driver's SolverRun (impact/driver.py): the
clock, the checkpoint, the energy and the summary. Each subclass makes its layout, state and step."""
from __future__ import annotations

import numpy as np


class ParticleRun:
    """An SPH run's part of the driver's interface, given `layout`, `h0`, `probe_table` and
    the state `s` of a subclass."""

    t = property(lambda self: self.s.t)
    step_count = property(lambda self: self.s.step)
    dt_prev = property(lambda self: self.s.dt_prev)

    def whole(self) -> bool:
        # No checkpoint before the first neighbour list.
        return self.s.x_build is not None

    def checkpoint(self, times):
        return self.s.checkpoint(times)

    def energy(self):
        s = self.s
        return s.kinetic + s.internal + s.contact_energy, s.energy0

    def probes_summary(self) -> dict:
        return self.probe_table.summary()

    def summary(self, loop_s: float, wall_s: float, step0: int) -> dict:
        s, n = self.s, self.layout.n
        # The half list holds each real pair once and each real–ghost pair once.
        ghost_pairs = int(np.count_nonzero(s.index >= n))
        return {
            "n_particles": n,
            "layout": self.layout.description,
            "geometry": self.case["sph.geometry"],
            "spacing": self.layout.spacing,
            "h0": self.h0,
            # Throughput of the time loop (set-up, e.g. the Voronoi masses, excluded).
            "loop_s": loop_s,
            "particle_steps_per_s": n * (s.step - step0) / loop_s if loop_s > 0 else 0.0,
            "pairs_per_step": int(len(s.index)),
            "dt_min": s.dt_min if s.step else 0.0,
            "dt_max": s.dt_max,
            "mean_neighbours": float(2 * len(s.index) - ghost_pairs) / n,
            "n_chunks": s.n_chunks,
            "neighbour_builds": s.n_builds,
            "contact_energy": s.contact_energy,
            "mass_total": float(s.m.sum()),
        }
