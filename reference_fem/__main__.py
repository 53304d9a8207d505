"""`python -m reference_fem run CASE.toml --out DIR [--t-end US] [--refine K] [--set KEY=VALUE ...]`"""
from __future__ import annotations

import sys

from impact.cli import run_command


def _runner():
    from .run import run
    return run


def _figure_of_merit(case, s):
    return (f"fem {case.name}: {s['status']} at t = {s['t_reached']:.4g} us; {s['n_elements']} elements, "
            f"{s['steps']} steps, {s['wall_s']:.2f} s wall, {s['element_steps_per_s']:.3g} element-steps/s, "
            f"energy error {100 * s['energy_relative_error']:+.3f} % (hourglass {s['hourglass_energy']:.3g})")


def main(argv=None) -> int:
    # Reaching the first inverted element is this reference's normal end (SPEC §5).
    return run_command(argv, prog="python -m reference_fem", solver="fem",
                       description="Axisymmetric Lagrangian FEM run of an impact case",
                       factor="refine", factor_key="fem.refine",
                       factor_help="refinement factor instead of fem.refine",
                       load_runner=_runner, figure_of_merit=_figure_of_merit,
                       ok_statuses=("complete", "element_inverted"))


if __name__ == "__main__":
    sys.exit(main())
