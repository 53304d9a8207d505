"""Grid convergence from three run records (Roache's GCI), reading records only.

`python -m comparisons.convergence --run FINE --run MEDIUM --run COARSE --column p8.ur --t 10.95`
prints each value at time t (linear interpolation in the history), the observed order
p = ln((f3 − f2)/(f2 − f1))/ln r for a constant refinement ratio r, the Richardson
extrapolate and the fine-grid GCI = Fs·|(f2 − f1)/f1|/(r^p − 1) with Fs = 1.25.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys

import numpy as np

from impact.records import FINISHED_STATUSES, RecordError, read_history, read_summary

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


def observed_order_uneven(f_fine, f_medium, f_coarse, r21, r32, iterations=100):
    """p for refinement ratios r21 = h2/h1, r32 = h3/h2 that differ a little (Celik et al.
    2008, the fixed point p = |ln|ε32/ε21| + q(p)|/ln r21); equals `observed_order` for r21 = r32."""
    e21, e32 = f_medium - f_fine, f_coarse - f_medium
    if e21 == 0 or e32 / e21 <= 0:
        raise ValueError(f"no monotone convergence: differences {e32:.4g} and {e21:.4g} (oscillatory or converged)")
    p = math.log(e32 / e21) / math.log(r21)
    for _ in range(iterations):
        q = math.log((r21**p - 1.0) / (r32**p - 1.0)) if p > 0 else 0.0
        p = abs(math.log(abs(e32 / e21)) + q) / math.log(r21)
    return p


@dataclasses.dataclass
class Convergence:
    """One quantity over a method's levels, finest first (SPEC §6 convergence)."""
    spacings: list
    values: list
    order: float | None        # observed order (None: fewer than 3 levels, or not monotone)
    order_used: float          # the order behind the extrapolate and the GCI
    extrapolate: float
    gci: float                 # relative uncertainty of the extrapolate (fine-grid GCI)
    note: str

    def to_dict(self):
        return dataclasses.asdict(self)

    def cells(self, scale=1.0):
        """Its report-table cells: levels (spacing: value × scale), observed order,
        extrapolate (× scale), GCI, note."""
        levels = "; ".join(f"{h:.4g}: {v * scale:.4g}" for h, v in zip(self.spacings, self.values))
        order = "—" if self.order is None else f"{self.order:.2f}"
        return [levels, order, f"{self.extrapolate * scale:.4g}", f"{100 * self.gci:.2f} %", self.note]


def convergence(spacings, values, assumed_order=1.0, order_bounds=(0.5, 2.0)) -> Convergence:
    """Order, Richardson extrapolate and GCI of a quantity on 2 or 3+ levels.

    Three levels (the finest three): the observed order, bounded to `order_bounds` for the
    extrapolate (an order above the schemes' formal 2 or near 0 is not believed), Fs = 1.25.
    Two levels, or three that do not converge monotonically: `assumed_order` and Fs = 3
    (Roache's factor when the order is not observed)."""
    pairs = sorted(zip(spacings, values))
    h = [a for a, _ in pairs]
    f = [b for _, b in pairs]
    if len(f) < 2:
        raise ValueError("a convergence study needs at least two levels")
    order, note, safety = None, "", SAFETY_FACTOR
    if len(f) >= 3:
        try:
            order = observed_order_uneven(f[0], f[1], f[2], h[1] / h[0], h[2] / h[1])
        except ValueError as exc:
            note = str(exc)
    else:
        note = f"two levels: order {assumed_order} assumed"
    if order is None:
        used, safety = assumed_order, 3.0
        note = note or f"order {assumed_order} assumed"
    else:
        used = min(max(order, order_bounds[0]), order_bounds[1])
        if used != order:
            note = f"observed order {order:.3g} bounded to {used:g}"
    r = h[1] / h[0]
    extrapolate = f[0] + (f[0] - f[1]) / (r**used - 1.0)
    if f[0] != 0.0:
        gci = safety * abs((f[1] - f[0]) / f[0]) / (r**used - 1.0)
    else:   # a relative uncertainty of zero (a quantity that vanishes on the finest level)
        gci = 0.0 if f[1] == f[0] else math.inf
        note = (note + "; " if note else "") + "finest value 0: relative GCI undefined"
    return Convergence(h, f, order, used, extrapolate, gci, note)


def extrapolates_agree(a: Convergence, b: Convergence, allowance):
    """(relative difference of the two extrapolates, its limit GCI_a + GCI_b + allowance)."""
    diff = abs(a.extrapolate - b.extrapolate) / abs(b.extrapolate)
    return diff, a.gci + b.gci + allowance


def convergence_of(runs, case, key, settings) -> Convergence:
    """The convergence of quantity `key` (comparisons.quantities.CONVERGENCE_QUANTITIES) over
    one method's runs, each at its own spacing; `settings` is tolerances.toml [convergence]."""
    from .quantities import CONVERGENCE_QUANTITIES, spacing_of

    fn = CONVERGENCE_QUANTITIES[key][3]
    if len(runs) < 2:
        method = runs[0].method.upper() if runs else "a method"
        raise ValueError(f"{method} has {len(runs)} level(s); a convergence study needs two or more")
    spacings = [spacing_of(r.summary) for r in runs]
    values = [fn(r.history, case) for r in runs]
    return convergence(spacings, values, settings["assumed_order"], tuple(settings["order_bounds"]))


def value_at(run_dir, column, t):
    s = read_summary(run_dir)
    h = read_history(run_dir, s if s["status"] in FINISHED_STATUSES else None)
    if column not in h.columns:
        raise RecordError(f"{run_dir}: no column {column!r}")
    if not (h["t"].iloc[0] <= t <= h["t"].iloc[-1]):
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
        # One physical model (SPEC §6): a grid study of two models measures nothing.
        from .checks import model_difference, physical_model
        models = [physical_model(read_summary(d)) for d in args.run]
        for d, model in zip(args.run[1:], models[1:]):
            diff = model_difference(model, models[0])
            if diff:
                raise RecordError(f"{d} solves a different physical model than {args.run[0]}: {diff}")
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
