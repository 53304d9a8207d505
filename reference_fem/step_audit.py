"""Which elements set the Lagrangian FEM's time step, and why (design §5, "The step").

    python -m reference_fem.step_audit CASE [--set fem.element_size=0.0025] [--t-end 10.95] [--every 200]

runs the Lagrangian step of reference_fem/run.py on the case without writing a record and,
every `--every` steps, finds the element whose transit time l/(Q + √(Q² + c²)) sets Δt (the
same functions the step calls, on the same state). It prints, per sample: t, Δt against the
first step's, the element's grid cell (i radial from the axis, j axial from the wall), its
centroid (r, z), its characteristic length against its initial one, its sound speed against
c0, its signal speed (with the bulk viscosity) over c, its aspect ratio and its worst scaled corner
Jacobian. At the end: the steps taken, and which cells set the step for what share of the
steps sampled. A setter whose length shrinks while its shape stays sound is strained by the
flow (physics); one whose worst scaled Jacobian collapses first is distorted by the mesh.
"""
from __future__ import annotations

import argparse
import math
import sys
from collections import Counter

import numpy as np

from impact.case import CaseError, load_case, parse_override, resolve_case
from impact.driver import one_step
from impact.schedule import OutputTimes

from . import run as fem_run
from .integrate import element_transit_times


class _NullWriter:
    """A record writer that keeps nothing: the audit measures the step, not the flow."""
    snapshots: list = []

    def add_history(self, row):
        pass

    def add_snapshot(self, t, *args, **kwargs):
        self.snapshots = [(t, None)]


class _Loop:
    status = "complete"
    message = ""


def _corner_quality(x, conn):
    """Each element's worst scaled corner Jacobian (1 for a rectangle, ≤ 0 inverted) and
    aspect ratio (longest edge over the shortest altitude of area/longest edge)."""
    corners = x[conn]                                    # (E, 4, 2)
    nxt, prv = np.roll(corners, -1, axis=1), np.roll(corners, 1, axis=1)
    a, b = nxt - corners, prv - corners
    cross = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    norms = np.linalg.norm(a, axis=2) * np.linalg.norm(b, axis=2)
    scaled = (cross / np.where(norms > 0, norms, 1.0)).min(axis=1)
    edges = np.linalg.norm(a, axis=2)
    d1, d2 = corners[:, 2] - corners[:, 0], corners[:, 3] - corners[:, 1]
    area = 0.5 * np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    longest = edges.max(axis=1)
    aspect = longest ** 2 / np.where(area > 0, area, np.nan)
    return scaled, aspect


def setter(s, cfg):
    """The element that sets the next step and its measures (dict), from the state at a step top."""
    live, invalid, rho, p, c = fem_run._stress(s, cfg)
    _, _, _, vol_rate = fem_run._rates(s, cfg, live, rho, p, c)
    length = s.geometry.length
    transit = element_transit_times(length, c, vol_rate, cfg.q1, cfg.q2)
    e = int(np.argmin(transit))
    # The signal speed over c: 1 without bulk viscosity, above 1 in a compressing element.
    q = cfg.q2 * c[e] + cfg.q1 * cfg.q1 * length[e] * max(-vol_rate[e], 0.0)
    scaled, aspect = _corner_quality(s.x, s.conn)
    centroid = s.x[s.conn[e]].mean(axis=0)
    return {"element": e, "cell": (e // s.nz, e % s.nz), "r": float(centroid[0]), "z": float(centroid[1]),
            "transit": float(transit[e]), "length": float(length[e]), "c": float(c[e]),
            "signal_over_c": float((q + math.hypot(q, c[e])) / c[e]),
            "aspect": float(aspect[e]), "jacobian": float(scaled[e]), "worst_jacobian": float(scaled.min())}


def audit(case, every: int, out=sys.stdout) -> dict:
    """Run the Lagrangian FEM on `case` to its end or first inverted element, sampling the
    step's setter every `every` steps (module docstring). Returns the tallies."""
    if case["fem.mode"] != "lagrangian":
        raise CaseError("the step audit runs the Lagrangian mode (fem.mode = 'lagrangian')")
    fr = fem_run.FEMRun(case)
    fr.start()
    s, cfg = fr.s, fr.cfg
    times = OutputTimes(case["fem.t_end"], [])
    writer, loop = _NullWriter(), _Loop()
    first = setter(s, cfg)
    length0 = s.geometry.length.copy()
    c0 = case["material.eos.C"]
    print(f"{s.n_elements} elements ({s.nr} x {s.nz}); first step's transit {first['transit']:.4g} us", file=out)
    print("t (us) | dt/dt0 | cell (i, j) | r, z (cm) | l/l0 | c/c0 | signal/c | aspect | scaled Jacobian | worst "
          "in mesh", file=out)
    cells = Counter()
    samples = 0
    while True:
        if s.step % every == 0:
            k = setter(s, cfg)
            cells[k["cell"]] += 1
            samples += 1
            print(f"{s.t:.4f} | {k['transit'] / first['transit']:.4f} | {k['cell']} | {k['r']:.4f}, {k['z']:.4f} | "
                  f"{k['length'] / length0[k['element']]:.3f} | {k['c'] / c0:.3f} | {k['signal_over_c']:.3f} | "
                  f"{k['aspect']:.2f} | {k['jacobian']:.3f} | {k['worst_jacobian']:.3f}", file=out)
        if one_step(fr, times, writer, loop, (case["fem.min_dt_ratio"], case["fem.max_steps"], "fem")):
            break
    print(f"ended at t = {s.t:.6g} us after {s.step} steps ({loop.status}{': ' + loop.message if loop.message else ''})",
          file=out)
    print("cells that set the step (share of the samples): "
          + ", ".join(f"{cell} {n / samples:.0%}" for cell, n in cells.most_common(6)), file=out)
    return {"steps": s.step, "t": s.t, "status": loop.status, "cells": dict(cells), "samples": samples,
            "nr": s.nr, "nz": s.nz}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m reference_fem.step_audit", description=__doc__.split("\n")[0])
    parser.add_argument("case")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--t-end", type=float, help="end time, µs (default the case's fem.t_end)")
    parser.add_argument("--every", type=int, default=200, help="sample every this many steps (default 200)")
    args = parser.parse_args(argv)
    if args.every < 1:
        parser.error(f"--every {args.every}: allowed an integer >= 1")
    try:
        overrides = dict(parse_override(text) for text in args.set)
        if args.t_end is not None:
            overrides["fem.t_end"] = args.t_end
        case = load_case(resolve_case(args.case), overrides)
        audit(case, args.every)
    except CaseError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
