"""`python -m sph.bench`: SPH speed on the paper case at resolutions 1 and 2 (short runs).

Prints particles, steps, mean neighbours, particle-steps/s, pair interactions/s and wall
time per resolution; the first run of a process includes JIT compilation (cold), so each
resolution runs once to warm the cache and is then timed.
"""
from __future__ import annotations

import os
import platform
import tempfile
from pathlib import Path

from impact.case import load_case

from .run import run

ROOT = Path(__file__).resolve().parent.parent
RUNS = ((1, 10.0), (2, 2.0))  # (resolution, simulated µs)


def main():
    case_path = ROOT / "cases" / "paper.toml"
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores")
    print(f"{'res':>3} {'particles':>9} {'steps':>6} {'nbrs':>6} {'p-steps/s':>10} {'pairs/s':>10} {'wall s':>7}")
    with tempfile.TemporaryDirectory() as tmp:
        for res, t_end in RUNS:
            case = load_case(case_path, {"sph.resolution": res, "sph.t_end": t_end})
            run(case, Path(tmp) / f"warm{res}", quiet=True)
            s = run(case, Path(tmp) / f"r{res}", quiet=True)
            pairs = s["particle_steps_per_s"] * s["mean_neighbours"]
            print(f"{res:>3} {s['n_particles']:>9} {s['steps']:>6} {s['mean_neighbours']:>6.1f} "
                  f"{s['particle_steps_per_s']:>10.3g} {pairs:>10.3g} {s['wall_s']:>7.2f}")


if __name__ == "__main__":
    main()
