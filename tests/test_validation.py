"""The V&V 20 verdict of ../shared/VV.md (comparisons/vv/validation.py): the model-error interval
E ± U_val inside U_max is PASS, wholly outside it FAIL, across its edge INCONCLUSIVE, and
|E| > U_val the separate finding "detectably different". The examples are VV.md's."""
import pytest

from comparisons.vv.convergence import convergence
from comparisons.vv.validation import FAIL, INCONCLUSIVE, PASS, validate, verdict


@pytest.mark.parametrize("E, U_val, U_max, want", [
    (0.0184, 0.0349, 0.05, INCONCLUSIVE),     # VV.md: the interval reaches 5.33 %, past 5 %
    (-0.15, 0.04, 0.05, FAIL),                # VV.md: the whole interval lies beyond −5 %
    (0.005, 0.001, 0.05, PASS),               # VV.md: within, and detectably different
    (0.0218, 0.0403, 0.05, INCONCLUSIVE),     # the r–z p8 u_r of the old report (+6.21 % at most)
    (0.03, 0.02, 0.05, PASS),                 # on the edge: |E| + U_val = U_max is inside
    (0.08, 0.03, 0.05, INCONCLUSIVE),         # on the edge the other way: |E| − U_val = U_max is not outside
])
def test_the_verdict_bounds_the_model_error(E, U_val, U_max, want):
    assert verdict(E, U_val, U_max) == want
    assert verdict(-E, U_val, U_max) == want      # the rule is symmetric in the sign of E


def test_validate_carries_the_numbers_and_the_finding():
    """E and U relative to |D|, U_val = √(U_S² + U_D²), the classes, and |E| > U_val flagged."""
    S = convergence([0.01, 0.02, 0.04], [1.005, 1.0051, 1.0054])    # R = 1/3: U = 3·1e-4 relative
    D = convergence([0.01, 0.02, 0.04], [1.0, 1.0001, 1.0004])
    v = validate(S, D, 0.05)
    assert v.verdict == PASS and v.detectably_different
    assert v.E == pytest.approx(0.005, rel=1e-9)
    assert v.U_val == pytest.approx((v.U_S ** 2 + v.U_D ** 2) ** 0.5, rel=1e-12)
    assert v.class_S == S.klass and v.class_D == D.klass and v.scale == 1.0


def test_a_declared_scale_replaces_the_reference_value():
    """relative_to: E and U divided by the declared scale (the reference curve's size over a
    window), not by a reference that may cross zero."""
    S = convergence([0.01, 0.02, 0.04], [0.02, 0.02, 0.02])
    D = convergence([0.01, 0.02, 0.04], [0.0, 0.0, 0.0])
    assert validate(S, D, 0.05).verdict == INCONCLUSIVE       # relative to 0: no relative error
    v = validate(S, D, 0.05, relative_to=1.0)
    assert v.E == pytest.approx(0.02) and v.U_val == 0.0 and v.verdict == PASS


def test_unverified_levels_cannot_decide():
    S = convergence([0.01, 0.02, 0.04], [1.0, 1.2, 1.1])      # a growing oscillation
    D = convergence([0.01, 0.02, 0.04], [1.0, 1.0, 1.0])
    v = validate(S, D, 0.5)
    assert v.verdict == INCONCLUSIVE and v.U_val is None and v.detectably_different is None


def test_resolving_power_counts_a_fail_only_where_the_unchanged_model_passes():
    """A control's FAIL detects its model change only where the same quantity PASSes the
    unchanged SPH family (design §6, "Negative controls"): a quantity the unchanged model does
    not pass cannot tell the change. The sweep's smallest counted change is the resolving power."""
    from types import SimpleNamespace as R

    from comparisons.vv.checks import resolving_power

    declared = {f"c0_{k}": {"kind": "model", "must_fail": [], "sweep": {"key": "material.eos.C", "factor": k / 100}}
                for k in (99, 95, 90)}
    gates = {"c0_99": [R(id="g", status="PASS")], "c0_95": [R(id="g", status="FAIL")],
             "c0_90": [R(id="g", status="FAIL")]}
    curves = {"c0_99": [R(id="a", status="FAIL")], "c0_95": [R(id="a", status="PASS")],
              "c0_90": [R(id="a", status="FAIL"), R(id="b", status="FAIL")]}
    unchanged_curves = [R(id="a", status="INCONCLUSIVE"), R(id="b", status="PASS")]
    power = resolving_power(declared, gates, curves, [R(id="g", status="PASS")], unchanged_curves)
    assert power["gates"] == {"change": pytest.approx(-0.05), "control": "c0_95", "monotone": True}
    # 'a' FAILs at −1 % but the unchanged family does not PASS it: not a detection.
    assert power["curves"] == {"change": pytest.approx(-0.10), "control": "c0_90", "monotone": True}
    assert [s["curves_not_counted"] for s in power["steps"]] == [["a"], [], ["a"]]
    # Without the unchanged family every FAIL counts, and −1 % is the smallest (not monotone).
    bare = resolving_power(declared, gates, curves)
    assert bare["curves"] == {"change": pytest.approx(-0.01), "control": "c0_99", "monotone": False}
