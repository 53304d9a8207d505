"""`python -m reference_fem run CASE.toml --out DIR [--t-end US] [--refine K] [--set KEY=VALUE ...]`"""
from __future__ import annotations

import argparse
import sys

from impact.case import CaseError, load_case, parse_override


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m reference_fem",
                                     description="Axisymmetric Lagrangian FEM run of an impact case")
    sub = parser.add_subparsers(dest="command", required=True)
    run_p = sub.add_parser("run", help="run a case and write its run record")
    run_p.add_argument("case", help="case file (TOML)")
    run_p.add_argument("--out", required=True, help="run record directory")
    run_p.add_argument("--t-end", type=str, help="end time (µs, or with units) instead of fem.t_end")
    run_p.add_argument("--refine", type=int, help="refinement factor instead of fem.refine")
    run_p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="override a dotted case key, e.g. fem.hourglass_qh=0.05")
    run_p.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    try:
        overrides = dict(parse_override(s) for s in args.set)
        if args.t_end is not None:
            overrides["fem.t_end"] = parse_override(f"v={args.t_end}")[1]
        if args.refine is not None:
            overrides["fem.refine"] = args.refine
        case = load_case(args.case, overrides)
        from .run import run  # Numba start-up only after the case is valid
        s = run(case, args.out, quiet=args.quiet)
    except CaseError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"fem {case.name}: {s['status']} at t = {s['t_reached']:.4g} us; {s['n_elements']} elements, "
          f"{s['steps']} steps, {s['wall_s']:.2f} s wall, {s['element_steps_per_s']:.3g} element-steps/s, "
          f"energy error {100 * s['energy_relative_error']:+.3f} % (hourglass {s['hourglass_energy']:.3g})")
    if s["status"] != "complete":
        print(f"  {s['message']}", file=sys.stderr)
    return 0 if s["status"] in ("complete", "element_inverted") else 1


if __name__ == "__main__":
    sys.exit(main())
