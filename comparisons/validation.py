"""Validation in the form of ASME V&V 20-2009 (README "Checks"): the comparison error E and
the validation uncertainty U_val of one quantity, and the verdict they allow.

E = S − D, the finest SPH level minus the finest FEM level (or minus the exact value, for a
verification against an analytic anchor), relative to |D|. U_val = √(U_S² + U_D²), each
method's numerical uncertainty from the one convergence procedure (comparisons/convergence.py;
U_input = 0: both methods solve one case file), relative to |D|. Then
- PASS: |E| ≤ U_val and U_val ≤ U_max, the difference is within what the levels resolve;
- FAIL: |E| > U_val, the methods differ by more than their numerical uncertainty;
- INCONCLUSIVE: U_val > U_max, or a method's levels are not verified (divergent): the levels
  cannot decide.
U_max is declared per quantity in tolerances.toml with its reason; nothing in it depends on
how far the SPH is from the FEM.
"""
from __future__ import annotations

import dataclasses
import math

from .convergence import Convergence

PASS, FAIL, INCONCLUSIVE = "PASS", "FAIL", "INCONCLUSIVE"


@dataclasses.dataclass
class Validation:
    E: float | None          # (S − D)/|D|
    U_val: float | None      # √(U_S² + U_D²)/|D|
    U_max: float
    verdict: str
    detail: str


def verdict(E: float, U_val: float, U_max: float) -> str:
    """The V&V 20 verdict of a comparison error and its validation uncertainty."""
    if abs(E) > U_val:
        return FAIL
    if U_val > U_max:
        return INCONCLUSIVE
    return PASS


def _describe(name, c: Convergence, scale, unit):
    if not c.verified:
        return f"{name} {c.fine * scale:.4g} {unit} ({c.klass}: not verified)"
    return f"{name} {c.fine * scale:.4g} ± {c.uncertainty * scale:.2g} {unit} ({c.klass}, {len(c.values)} levels)"


def validate(S: Convergence, D: Convergence | None, u_max: float, exact: float | None = None,
             scale: float = 1.0, unit: str = "") -> Validation:
    """V&V 20 of the SPH levels S against the FEM levels D, or against `exact` (D None)."""
    if D is None and exact is None:
        raise ValueError("validate needs FEM levels or an exact value")
    d_value = exact if D is None else D.fine
    d_text = (f"exact {exact * scale:.4g} {unit}" if D is None else _describe("FEM", D, scale, unit))
    detail = f"{_describe('SPH', S, scale, unit)} against {d_text}"
    unverified = [name for name, c in (("SPH", S), ("FEM", D)) if c is not None and not c.verified]
    if d_value == 0.0:
        return Validation(None, None, u_max, INCONCLUSIVE, detail + "; the reference is 0: no relative error")
    E = (S.fine - d_value) / abs(d_value)
    if unverified:
        return Validation(E, None, u_max, INCONCLUSIVE,
                          f"{detail}; E = {100 * E:+.2f} %; {' and '.join(unverified)} levels not verified: "
                          "the levels cannot decide")
    u_d = 0.0 if D is None else D.uncertainty
    U_val = math.hypot(S.uncertainty, u_d) / abs(d_value)
    v = verdict(E, U_val, u_max)
    why = {PASS: "|E| ≤ U_val ≤ U_max", FAIL: "|E| > U_val: they differ",
           INCONCLUSIVE: f"U_val > U_max = {100 * u_max:.3g} %: the levels cannot decide"}[v]
    return Validation(E, U_val, u_max, v, f"{detail}; E = {100 * E:+.2f} % ± {100 * U_val:.2f} %: {why}")
