"""Grid convergence from three run records (Roache's GCI), reading records only.

`python -m comparisons.convergence --run FINE --run MEDIUM --run COARSE --column p8.ur --t 10.95`
prints each value at time t (linear interpolation in the history), the observed order
p = ln((f3 − f2)/(f2 − f1))/ln r for a constant refinement ratio r, the Richardson
extrapolate and the fine-grid GCI = Fs·|(f2 − f1)/f1|/(r^p − 1) with Fs = 1.25.
"""
from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from impact.records import RecordError, read_history, read_summary

SAFETY_FACTOR = 1.25  # Roache's Fs for a three-grid study


def observed_order(f_fine, f_medium, f_coarse, ratio):
    """p from three solutions on grids refined by a constant ratio (fine first)."""
    num, den = f_coarse - f_medium, f_medium - f_fine
    if den == 0 or num / den <= 0:
        raise ValueError(f"no monotone convergence: differences {num:.4g} and {den:.4g} (oscillatory or converged)")
    return math.log(num / den) / math.log(ratio)


def grid_convergence_index(f_fine, f_medium, ratio, order, safety=SAFETY_FACTOR):
    """Fine-grid GCI, relative: Fs·|(f_medium − f_fine)/f_fine|/(r^p − 1)."""
    return safety * abs((f_medium - f_fine) / f_fine) / (ratio**order - 1.0)


def value_at(run_dir, column, t):
    h = read_history(run_dir)
    if column not in h.columns:
        raise RecordError(f"{run_dir}: no column {column!r}")
    if not (h["t"].iloc[0] <= t <= h["t"].iloc[-1]):
        s = read_summary(run_dir)
        raise RecordError(f"{run_dir}: t = {t} us is outside the run (status {s['status']}, reached {s['t_reached']:.4g} us)")
    return float(np.interp(t, h["t"], h[column]))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m comparisons.convergence", description=__doc__.split("\n")[0])
    parser.add_argument("--run", action="append", required=True, help="run record, finest first (three)")
    parser.add_argument("--column", required=True, help="history column, e.g. p8.ur")
    parser.add_argument("--t", type=float, required=True, help="time (µs)")
    parser.add_argument("--ratio", type=float, default=2.0, help="refinement ratio between the grids")
    args = parser.parse_args(argv)
    if len(args.run) != 3:
        parser.error("give exactly three --run records, finest first")
    try:
        f1, f2, f3 = (value_at(d, args.column, args.t) for d in args.run)
    except RecordError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{args.column} at t = {args.t} us: fine {f1:.6g}, medium {f2:.6g}, coarse {f3:.6g}")
    try:
        p = observed_order(f1, f2, f3, args.ratio)
    except ValueError as exc:
        print(f"observed order: {exc}")
        return 1
    extrapolated = f1 + (f1 - f2) / (args.ratio**p - 1.0)
    gci = grid_convergence_index(f1, f2, args.ratio, p)
    print(f"observed order p = {p:.3f}; extrapolated {extrapolated:.6g}; GCI(fine) = {100 * gci:.2f} % (Fs = {SAFETY_FACTOR})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
