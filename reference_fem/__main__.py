"""`python -m reference_fem run CASE.toml --out DIR [--t-end US] [--refine K] [--set KEY=VALUE ...]`
(also `jetbench run fem ...`)."""
from __future__ import annotations

import sys

from impact.cli import RunCommand, compiling_note, run_command
from impact.contract import FINISHED_STATUSES


def _runner():
    from .run import run
    return run


def _figure_of_merit(case, s):
    # The rate is the time loop's, without the compilation (impact/compiling.py).
    return (f"fem {case.name}: {s['status']} at t = {s['t_reached']:.4g} us; {s['n_elements']} elements, "
            f"{s['steps']} steps, {s['wall_s']:.2f} s wall{compiling_note(s)}, {s['element_steps_per_s']:.3g} element-steps/s, "
            f"energy error {100 * s['energy_relative_error']:+.3f} % (hourglass {s['hourglass_energy']:.3g})")


# Reaching the first inverted element is this reference's normal end (design §5).
COMMAND = RunCommand(solver="fem", description="Axisymmetric FEM run of an impact case (Lagrangian or ALE)",
                     factor="refine", factor_key="fem.refine", factor_help="refinement factor instead of fem.refine",
                     load_runner=_runner, figure_of_merit=_figure_of_merit,
                     ok_statuses=FINISHED_STATUSES)


def main(argv=None) -> int:
    return run_command(argv, COMMAND, prog="python -m reference_fem")


if __name__ == "__main__":
    sys.exit(main())
