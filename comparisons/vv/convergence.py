"""Grid convergence of one quantity over a method's levels: one procedure for the report,
the command line, the study tables and the trade-off (README "Convergence").

Three levels, fine first (f1, f2, f3 at spacings h1 < h2 < h3): ε21 = f2 − f1,
ε32 = f3 − f2 and R = ε21/ε32 (Stern et al. 2001) classify the triple:
- monotone convergent (0 < R < 1): the observed order p by Celik et al.'s (2008) iteration
  for uneven ratios; Fs = 1.25 and p itself when |p − p_f|/p_f ≤ 0.1 (p_f the scheme's
  formal order, tolerances.toml), else Fs = 3 and p = min(max(0.5, p_obs), p_f) (Roache 1998;
  Oberkampf & Roy 2010 §8.6); the Richardson estimate f1 + ε12/(r21^p − 1) and
  U = Fs·|ε21|/(r21^p − 1);
- oscillatory (−1 ≤ R < 0): no extrapolate; the fine value, U = ½ (max − min) of the levels;
- growing oscillation (R < −1: the change grows while its sign alternates): "not verified";
- divergent (R ≥ 1, or ε32 = 0 ≠ ε21): "not verified", no order, no estimate, no U;
- the two finest equal (R = 0, ε32 ≠ 0): the fine value, U = max − min of all the levels, never 0
  unless every level is equal;
- converged (ε21 = ε32 = 0): the fine value, U = 0.
Two levels: not classified; the fine value, U = 3·|ε21|/(r21^p_f − 1) (Roache's two-grid
factor). Four or more: the finest triple classifies them as above, and a monotone set is
fitted by weighted least squares, f = f0 + α h^p, as Eça & Hoekstra (2014) do
(`least_squares_convergence`). The procedure is ../shared/VV.md's (README "Convergence").

`python -m comparisons.vv.convergence --level SPACING:VALUE ...` (or `--run DIR ... --column
C --t T`) prints the class, the order, the estimate and its uncertainty; exit 0 for any
class, 2 for a usage or record error.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys

import numpy as np

from impact.contract import FINISHED_STATUSES, RecordError
from impact.reading import read_history, read_summary

from .models import model_difference, physical_model
from .quantities import CONVERGENCE_QUANTITIES, spacing_of

MONOTONE, OSCILLATORY, GROWING, DIVERGENT, CONVERGED, TWO_LEVELS = (
    "monotone convergent", "oscillatory", "growing oscillation", "divergent", "converged", "two levels")
FS_CLOSE, FS_FAR = 1.25, 3.0     # Roache's safety factors: order observed near p_f, or not
ORDER_CLOSE = 0.1                # |p − p_f|/p_f within which the observed order is the formal one
ORDER_FLOOR = 0.5                # the lowest order an estimate is allowed to use
LSQ_ORDER_RANGE = (0.5, 2.1)     # Eça & Hoekstra: a fitted order in [0.5, 2.1) earns Fs = 1.25 (with σ < Δ)


def observed_order_uneven(f_fine, f_medium, f_coarse, r21, r32, iterations=200):
    """p of a monotone convergent triple (ε32/ε21 > 0) on refinement ratios r21 = h2/h1 and
    r32 = h3/h2: Celik et al. (2008), p = [ln(ε32/ε21) + q(p)]/ln r21 with
    q(p) = ln[(r21^p − 1)/(r32^p − 1)], iterated from q = 0. ValueError for any other triple
    (no sign is hidden)."""
    e21, e32 = f_medium - f_fine, f_coarse - f_medium
    if e21 == 0 or e32 == 0 or e32 / e21 <= 0:
        raise ValueError(f"not monotone convergent: ε21 = {e21:.4g}, ε32 = {e32:.4g}")
    base = math.log(e32 / e21)
    p = base / math.log(r21)
    for _ in range(iterations):
        if p <= 0:
            break
        q = math.log((r21 ** p - 1.0) / (r32 ** p - 1.0))
        p_new = (base + q) / math.log(r21)
        if abs(p_new - p) < 1e-13 * max(1.0, abs(p)):
            p = p_new
            break
        p = p_new
    return p


@dataclasses.dataclass
class Convergence:
    """One quantity over a method's levels, finest first."""
    spacings: list
    values: list
    klass: str                    # MONOTONE | OSCILLATORY | DIVERGENT | CONVERGED | TWO_LEVELS | "fit ..."
    R: float | None               # ε21/ε32 of the finest triple
    order: float | None           # observed order (monotone, or the fit's)
    order_used: float | None      # the order behind the estimate
    safety: float | None          # Fs
    estimate: float | None        # None: not verified
    uncertainty: float | None     # absolute U of the estimate; None: not verified
    rule: str                     # how the estimate and U were made, in words

    @property
    def verified(self) -> bool:
        return self.estimate is not None

    @property
    def fine(self) -> float:
        return self.values[0]

    @property
    def relative_uncertainty(self) -> float | None:
        """U / |f1| (None when not verified; inf when f1 = 0 and U > 0)."""
        if self.uncertainty is None:
            return None
        if self.values[0] == 0.0:
            return 0.0 if self.uncertainty == 0.0 else math.inf
        return self.uncertainty / abs(self.values[0])

    def to_dict(self):
        return dataclasses.asdict(self)

    def cells(self, scale=1.0):
        """Its report-table cells: levels (spacing: value × scale), class (with R), observed
        order, estimate ± U (× scale, and U relative), rule."""
        levels = "; ".join(f"{h:.4g}: {v * scale:.4g}" for h, v in zip(self.spacings, self.values))
        klass = self.klass + (f" (R = {self.R:.3g})" if self.R is not None and math.isfinite(self.R) else "")
        order = "—" if self.order is None else f"{self.order:.2f}"
        if self.verified:
            rel = self.relative_uncertainty
            est = (f"{self.estimate * scale:.4g} ± {self.uncertainty * scale:.2g}"
                   + (f" ({100 * rel:.2f} %)" if rel is not None and math.isfinite(rel) else ""))
        else:
            est = "not verified"
        return [levels, klass, order, est, self.rule]


CELL_HEADER = "| levels (spacing cm: value) | class | observed order | estimate ± U | rule |"


def _safety_and_order(p_obs, formal):
    """(Fs, order used, words) of Roache's rule for an observed order."""
    if p_obs is not None and math.isfinite(p_obs) and abs(p_obs - formal) / formal <= ORDER_CLOSE:
        return FS_CLOSE, p_obs, f"observed order within {ORDER_CLOSE:.0%} of the formal {formal:g}: Fs = {FS_CLOSE}"
    used = formal if p_obs is None or not math.isfinite(p_obs) else min(max(ORDER_FLOOR, p_obs), formal)
    return FS_FAR, used, (f"observed order not the formal {formal:g}: Fs = {FS_FAR:g}, p = min(max({ORDER_FLOOR}, "
                          f"p_obs), p_f) = {used:.3g}")


def convergence(spacings, values, formal_order=1.0) -> Convergence:
    """The class, estimate and uncertainty of a quantity on its levels (module docstring)."""
    if formal_order <= 0:
        raise ValueError(f"formal order {formal_order}: must be > 0")
    pairs = sorted(zip(spacings, values))
    h = [float(a) for a, _ in pairs]
    f = [float(b) for _, b in pairs]
    if len(f) < 2:
        raise ValueError("a convergence study needs at least two levels")
    if len(set(h)) != len(h) or h[0] <= 0:
        raise ValueError(f"spacings {h}: must be positive and distinct")
    if not all(math.isfinite(v) for v in f):
        raise ValueError(f"values {f}: must be finite")
    if len(f) == 2:
        r = h[1] / h[0]
        u = FS_FAR * abs(f[1] - f[0]) / (r ** formal_order - 1.0)
        return Convergence(h, f, TWO_LEVELS, None, None, formal_order, FS_FAR, f[0], u,
                           f"two levels: the fine value, U = {FS_FAR:g}·|ε21|/(r^p_f − 1), p_f = {formal_order:g}")
    e21, e32 = f[1] - f[0], f[2] - f[1]
    r21 = h[1] / h[0]
    if e21 == 0 and e32 == 0:
        return Convergence(h, f, CONVERGED, None, None, None, None, f[0], 0.0, "no change between levels: U = 0")
    if e32 == 0:
        return Convergence(h, f, DIVERGENT, math.inf, None, None, None, None, None,
                           "ε32 = 0 ≠ ε21: the change grows on refinement; not verified")
    R = e21 / e32
    if R < -1:
        return Convergence(h, f, GROWING, R, None, None, None, None, None,
                           "R < −1: the change grows on refinement while its sign alternates; not verified")
    if R < 0:
        u = 0.5 * (max(f) - min(f))
        return Convergence(h, f, OSCILLATORY, R, None, None, None, f[0], u,
                           "oscillatory: the fine value, U = ½ (max − min) of the levels; no extrapolate")
    if R >= 1:
        return Convergence(h, f, DIVERGENT, R, None, None, None, None, None,
                           "R ≥ 1: the change does not shrink on refinement; not verified")
    if e21 == 0:    # R = 0: the two finest agree exactly, the coarser does not
        return Convergence(h, f, MONOTONE, 0.0, None, None, None, f[0], max(f) - min(f),
                           "ε21 = 0 ≠ ε32: the two finest levels agree; the fine value, U = max − min of the levels")
    if len(f) >= 4:
        return least_squares_convergence(h, f, formal_order, R)
    p_obs = observed_order_uneven(f[0], f[1], f[2], r21, h[2] / h[1])
    safety, used, words = _safety_and_order(p_obs, formal_order)
    estimate = f[0] + (f[0] - f[1]) / (r21 ** used - 1.0)
    u = safety * abs(e21) / (r21 ** used - 1.0)
    return Convergence(h, f, MONOTONE, R, p_obs, used, safety, estimate, u, words)


def least_squares_convergence(h, f, formal_order=1.0, R=None) -> Convergence:
    """Four or more levels whose finest triple is monotone convergent, as Eça & Hoekstra (2014)
    and ../shared/VV.md: f = f0 + α h^p fitted by least squares weighted by w_i ∝ 1/h_i
    (Σ w = 1; the finest levels weigh most), p searched over (0, 8] and refined; when the fitted
    p is not in [0.5, 2 p_f) the two-parameter fits with p = p_f and p = 2 p_f are taken instead
    and the one of smaller standard deviation kept. σ = √(n Σ w_i r_i² / (n − k)), r_i the
    residuals and k the fit's parameters (3 with a free order, 2 with a fixed one); the data
    range Δ = (max − min)/(n − 1); ε = |f0 − f1|. Fs = 1.25 when the order is within [0.5, 2.1)
    and σ < Δ, else 3. U = Fs·ε + σ + |f1 − fit(h1)| when σ < Δ, and 3σ/Δ·(ε + σ + |f1 − fit(h1)|)
    when the data scatter more than they change."""
    from scipy.optimize import minimize_scalar

    h, f = np.asarray(h, float), np.asarray(f, float)
    n = len(h)
    x = h / h[0]
    w = (1.0 / h) / (1.0 / h).sum()
    sw = np.sqrt(w)

    def fit(p, k):
        A = np.column_stack([np.ones(n), x ** p])
        coef, *_ = np.linalg.lstsq(A * sw[:, None], f * sw, rcond=None)
        resid = f - A @ coef
        return coef, float(np.sqrt(n * (w * resid ** 2).sum() / max(n - k, 1)))

    grid = np.linspace(0.05, 8.0, 160)
    best = int(np.argmin([fit(p, 3)[1] for p in grid]))
    lo, hi = grid[max(best - 1, 0)], grid[min(best + 1, len(grid) - 1)]
    p_fit = float(minimize_scalar(lambda p: fit(p, 3)[1], bounds=(lo, hi), method="bounded",
                                  options={"xatol": 1e-10}).x)
    spread = float(f.max() - f.min()) / (n - 1)
    (f0, alpha), sigma = fit(p_fit, 3)
    p_used = p_fit
    if not (ORDER_FLOOR <= p_fit < 2 * formal_order):
        sigma, p_used = min((fit(p, 2)[1], p) for p in (formal_order, 2 * formal_order))
        (f0, alpha), sigma = fit(p_used, 2)
    eps = abs(f0 - f[0])
    misfit = abs(f[0] - (f0 + alpha))
    in_range = LSQ_ORDER_RANGE[0] <= p_used < LSQ_ORDER_RANGE[1]
    if sigma < spread:
        safety = FS_CLOSE if in_range else FS_FAR
        u = safety * eps + sigma + misfit
        words = (f"weighted least squares over {n} levels (Eça & Hoekstra 2014): p = {p_used:.3g}, Fs = {safety:g}, "
                 "U = Fs·ε + σ + |f1 − fit|")
    else:
        safety = FS_FAR
        u = 3.0 * sigma / spread * (eps + sigma + misfit)
        words = (f"weighted least squares over {n} levels, σ ≥ Δ = (max − min)/(n − 1): "
                 "U = 3σ/Δ·(ε + σ + |f1 − fit|)")
    return Convergence(list(h), list(f), MONOTONE, R, p_fit, p_used, safety, float(f0), float(u), words)


def convergence_of(runs, case, key, settings, method=None) -> Convergence:
    """The convergence of quantity `key` (comparisons.vv.quantities.CONVERGENCE_QUANTITIES) over
    one method's runs, each at its own spacing; `settings` is tolerances.toml [convergence],
    whose `formal_order` names each method's formal order."""

    fn = CONVERGENCE_QUANTITIES[key][3]
    if len(runs) < 2:
        name = runs[0].method.upper() if runs else "a method"
        raise ValueError(f"{name} has {len(runs)} level(s); a convergence study needs two or more")
    spacings = [spacing_of(r.summary) for r in runs]
    values = [fn(r.history, case) for r in runs]
    return convergence(spacings, values, formal_order(settings, method or runs[0].method))


def formal_order(settings, method) -> float:
    """The formal order tolerances.toml declares for `method` ("sph" or "fem")."""
    return float(settings["formal_order"][method])


def value_at(run_dir, column, t):
    s = read_summary(run_dir)
    h = read_history(run_dir, s if s["status"] in FINISHED_STATUSES else None)
    if column not in h.columns:
        raise RecordError(f"{run_dir}: no column {column!r}")
    if not (h["t"].iloc[0] <= t <= h["t"].iloc[-1]):
        raise RecordError(f"{run_dir}: t = {t} us is outside the run (status {s['status']}, reached {s['t_reached']:.4g} us)")
    return float(np.interp(t, h["t"], h[column]))


def _level(text):
    try:
        h, v = text.split(":", 1)
        return float(h), float(v)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected SPACING:VALUE, e.g. 0.01:0.0621") from None


def main(argv=None, prog="python -m comparisons.vv.convergence") -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n")[0])
    parser.add_argument("--level", action="append", type=_level, default=[], metavar="SPACING:VALUE",
                        help="one level: its spacing and the quantity's value (repeat; any order)")
    parser.add_argument("--run", action="append", default=[], help="run record (repeat), instead of --level")
    parser.add_argument("--column", help="with --run: the history column, e.g. p8.ur")
    parser.add_argument("--t", type=float, help="with --run: the time (µs)")
    parser.add_argument("--formal-order", type=float, default=1.0, help="the scheme's formal order p_f (default 1)")
    args = parser.parse_args(argv)
    try:
        levels = list(args.level)
        if args.run:
            if args.column is None or args.t is None:
                parser.error("--run needs --column and --t")

            summaries = [read_summary(d) for d in args.run]
            models = [physical_model(s) for s in summaries]
            for d, model in zip(args.run[1:], models[1:]):
                diff = model_difference(model, models[0])
                if diff:     # a grid study of two models measures nothing
                    raise RecordError(f"{d} solves a different physical model than {args.run[0]}: {diff}")
            levels += [(spacing_of(s), value_at(d, args.column, args.t)) for d, s in zip(args.run, summaries)]
        if len(levels) < 2:
            parser.error("give two or more levels (--level SPACING:VALUE, or --run DIR)")
        conv = convergence([h for h, _ in levels], [v for _, v in levels], args.formal_order)
    except (RecordError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print("levels (spacing: value): " + "; ".join(f"{h:.6g}: {v:.6g}" for h, v in zip(conv.spacings, conv.values)))
    print(f"class: {conv.klass}" + (f" (R = {conv.R:.4g})" if conv.R is not None else ""))
    print(f"observed order: {'—' if conv.order is None else f'{conv.order:.4g}'}")
    if conv.verified:
        rel = conv.relative_uncertainty
        print(f"estimate: {conv.estimate:.6g} ± {conv.uncertainty:.4g}"
              + (f" ({100 * rel:.3g} %)" if rel is not None and math.isfinite(rel) else ""))
    else:
        print("estimate: not verified")
    print(f"rule: {conv.rule}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
