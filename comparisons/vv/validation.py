"""Validation in the form of ASME V&V 20-2009 (../shared/VV.md, README "Checks"): the
comparison error E and the validation uncertainty U_val of one quantity, and the verdict
they allow.

E = S − D, the finest SPH level minus the finest FEM level (or minus the exact value, for a
verification against an analytic anchor), relative to a scale: |D| by default, or a declared
one (comparisons/vv/curves.py: the reference curve's size over its window). U_val = √(U_S² + U_D²),
each method's numerical uncertainty from the one convergence procedure
(comparisons/vv/convergence.py; U_input = 0: both methods solve one case file), relative to the
same scale. V&V 20 bounds the model error by δ ∈ [E − U_val, E + U_val], so against the
requirement U_max:
- PASS: |E| + U_val ≤ U_max, the whole interval lies within the requirement;
- FAIL: |E| − U_val > U_max, the whole interval lies outside it;
- INCONCLUSIVE: otherwise, or a method's levels are not verified (divergent, or an oscillation
  that grows): the levels cannot decide.
Separately, |E| > U_val is the finding "detectably different": the methods differ by more than
their numerical noise, whether or not that matters for U_max. U_max is declared per quantity in
tolerances.toml with its reason; nothing in it depends on how far the SPH is from the FEM.
"""
from __future__ import annotations

import dataclasses
import math

from .convergence import Convergence

PASS, FAIL, INCONCLUSIVE = "PASS", "FAIL", "INCONCLUSIVE"


@dataclasses.dataclass
class Validation:
    E: float | None          # (S − D)/scale
    U_val: float | None      # √(U_S² + U_D²)/scale
    U_max: float
    verdict: str
    detail: str
    U_S: float | None = None             # the SPH's numerical uncertainty / scale
    U_D: float | None = None             # the FEM's (0 against an exact value) / scale
    class_S: str | None = None           # the SPH levels' convergence class
    class_D: str | None = None           # the FEM levels' ("exact" against an exact value)
    detectably_different: bool | None = None     # |E| > U_val (None where U_val is not known)
    scale: float | None = None           # what E and U are relative to, in the quantity's unit

    def numbers(self) -> dict:
        """The fields checks.json keeps for a validation entry."""
        return {k: getattr(self, k) for k in NUMBER_FIELDS + ("verdict",)}


# A validation's numbers as checks.json carries them (comparisons/vv/checks.py adds where they were taken).
NUMBER_FIELDS = ("E", "U_val", "U_max", "U_S", "U_D", "class_S", "class_D", "detectably_different", "scale")


def verdict(E: float, U_val: float, U_max: float) -> str:
    """The V&V 20 verdict of a comparison error and its validation uncertainty (module
    docstring): the interval E ± U_val inside U_max, outside it, or across its edge."""
    if abs(E) + U_val <= U_max:
        return PASS
    if abs(E) - U_val > U_max:
        return FAIL
    return INCONCLUSIVE


def _describe(name, c: Convergence, scale, unit):
    if not c.verified:
        return f"{name} {c.fine * scale:.4g} {unit} ({c.klass}: not verified)"
    levels = "" if len(c.values) == 2 else f", {len(c.values)} levels"
    return f"{name} {c.fine * scale:.4g} ± {c.uncertainty * scale:.2g} {unit} ({c.klass}{levels})"


WHY = {PASS: "|E| + U_val ≤ U_max: the model-error interval lies within the requirement",
       FAIL: "|E| − U_val > U_max: the model-error interval lies outside the requirement",
       INCONCLUSIVE: "the model-error interval crosses U_max: the levels cannot decide"}


def validate(S: Convergence, D: Convergence | None, u_max: float, exact: float | None = None,
             scale: float = 1.0, unit: str = "", relative_to: float | None = None) -> Validation:
    """V&V 20 of the SPH levels S against the FEM levels D, or against `exact` (D None).
    `scale` and `unit` only format the words; `relative_to` is what E and U are divided by
    (default |D|, the reference value)."""
    if D is None and exact is None:
        raise ValueError("validate needs FEM levels or an exact value")
    d_value = exact if D is None else D.fine
    d_text = (f"exact {exact * scale:.4g} {unit}" if D is None else _describe("FEM", D, scale, unit))
    detail = f"{_describe('SPH', S, scale, unit)} against {d_text}"
    unverified = [name for name, c in (("SPH", S), ("FEM", D)) if c is not None and not c.verified]
    base = abs(d_value) if relative_to is None else abs(relative_to)
    classes = dict(class_S=S.klass, class_D="exact" if D is None else D.klass, scale=base)
    if base == 0.0:
        return Validation(None, None, u_max, INCONCLUSIVE, detail + "; the reference is 0: no relative error",
                          **classes)
    E = (S.fine - d_value) / base
    u_s = None if S.uncertainty is None else S.uncertainty / base
    u_d = 0.0 if D is None else (None if D.uncertainty is None else D.uncertainty / base)
    if unverified:
        return Validation(E, None, u_max, INCONCLUSIVE,
                          f"{detail}; E = {100 * E:+.2f} %; {' and '.join(unverified)} levels not verified: "
                          "the levels cannot decide", U_S=u_s, U_D=u_d, **classes)
    U_val = math.hypot(u_s, u_d)
    v = verdict(E, U_val, u_max)
    different = abs(E) > U_val
    return Validation(E, U_val, u_max, v,
                      f"{detail}; E = {100 * E:+.2f} % ± {100 * U_val:.2f} % against U_max = {100 * u_max:.3g} %: "
                      f"{WHY[v]}" + ("; detectably different (|E| > U_val)" if different else ""),
                      U_S=u_s, U_D=u_d, detectably_different=different, **classes)
