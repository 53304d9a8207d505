"""`python -m sph run CASE.toml --out DIR [--t-end US] [--resolution K] [--set KEY=VALUE ...]`"""
from __future__ import annotations

import argparse
import sys

from impact.case import CaseError, load_case, parse_override


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sph", description="SPH run of an impact case")
    sub = parser.add_subparsers(dest="command", required=True)
    run_p = sub.add_parser("run", help="run a case and write its run record")
    run_p.add_argument("case", help="case file (TOML)")
    run_p.add_argument("--out", required=True, help="run record directory")
    run_p.add_argument("--t-end", type=str, help="end time (µs, or with units) instead of sph.t_end")
    run_p.add_argument("--resolution", type=int, help="resolution factor instead of sph.resolution")
    run_p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="override a dotted case key, e.g. sph.courant=0.2")
    run_p.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)

    try:
        overrides = dict(parse_override(s) for s in args.set)
        if args.t_end is not None:
            overrides["sph.t_end"] = parse_override(f"v={args.t_end}")[1]
        if args.resolution is not None:
            overrides["sph.resolution"] = args.resolution
        case = load_case(args.case, overrides)
        from .run import run  # Numba start-up only after the case is valid
        summary = run(case, args.out, quiet=args.quiet)
    except CaseError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    # The figure of merit of every run.
    print(f"sph {case.name}: {summary['status']} at t = {summary['t_reached']:.4g} us; "
          f"{summary['n_particles']} particles, {summary['steps']} steps, {summary['wall_s']:.2f} s wall, "
          f"{summary['particle_steps_per_s']:.3g} particle-steps/s, "
          f"energy error {100 * summary['energy_relative_error']:+.3f} %")
    if summary["status"] != "complete":
        print(f"  {summary['message']}", file=sys.stderr)
    return 0 if summary["status"] == "complete" else 1


if __name__ == "__main__":
    sys.exit(main())
