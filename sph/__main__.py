"""`python -m sph run CASE.toml --out DIR [--t-end US] [--resolution K] [--set KEY=VALUE ...]`
(also `jetbench run sph ...`)."""
from __future__ import annotations

import sys

from impact.cli import RunCommand, compiling_note, run_command


def _runner():
    from .run import run
    return run


def _figure_of_merit(case, s):
    # The rate is the time loop's, without the compilation (impact/compiling.py).
    return (f"sph {case.name}: {s['status']} at t = {s['t_reached']:.4g} us; {s['n_particles']} particles, "
            f"{s['steps']} steps, {s['wall_s']:.2f} s wall{compiling_note(s)}, {s['particle_steps_per_s']:.3g} particle-steps/s, "
            f"energy error {100 * s['energy_relative_error']:+.3f} %")


COMMAND = RunCommand(solver="sph", description="SPH run of an impact case", factor="resolution",
                     factor_key="sph.resolution", factor_help="resolution factor instead of sph.resolution",
                     load_runner=_runner, figure_of_merit=_figure_of_merit)


def main(argv=None) -> int:
    return run_command(argv, COMMAND, prog="python -m sph")


if __name__ == "__main__":
    sys.exit(main())
